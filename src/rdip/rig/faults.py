"""Fault injection on the simulated rig (docs/reference/reliability.md#fault-injection).

Plant faults are wrappers implementing the `rdip.rig.plant.Plant` protocol around a real plant;
each acts from step `at` on (step k is the k-th `measure()` / `step()` pair, t = k dt):

    EncoderJump         one encoder's reading jumps by N counts and stays offset
    FrozenEncoder       one encoder's reading stops changing (it repeats the reading before `at`)
    DroppedMeasurement  the sample at `at` repeats the previous reading (one stale sample)
    DroppedCommand      the command of step `at` is lost: the drive holds the previous one
    ActuatorSaturation  the drive's acceleration limit drops to `limit` [rad/s^2]

File faults change what the controller is built from, not the rig: `scaled_params` (a parameter
file with some fields off by a factor) and `swapped_trajectory` (transition k's slot holds
another transition's trajectory).

The cases of `rdip faults` built from these, and their flight, live in rdip.experiment.studies.faults.
"""

from __future__ import annotations

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.core.params import Params
from rdip.rig.plant import Plant

ENCODERS = ("theta", "alpha", "beta")


def _encoder(name: str) -> int:
    if name not in ENCODERS:
        raise ValueError(f"encoder: expected one of {', '.join(ENCODERS)}, got {name!r}")
    return ENCODERS.index(name)


class _Wrapped:
    """A plant behind a fault acting from step `at` on; counts the steps itself."""

    def __init__(self, plant: Plant, at: int):
        if at < 0:
            raise ValueError(f"at: expected a step >= 0, got {at}")
        self.plant = plant
        self.at = int(at)
        self.k = 0  # the current step: measure() and then step() of step k

    @property
    def state(self) -> np.ndarray:
        return self.plant.state

    @property
    def u_actual(self) -> float:
        return self.plant.u_actual

    def measure(self) -> np.ndarray:
        return self._measure(self.plant.measure())

    def step(self, u_cmd: float) -> None:
        self.plant.step(self._command(u_cmd))
        self.k += 1

    def _measure(self, y: np.ndarray) -> np.ndarray:
        return y

    def _command(self, u: float) -> float:
        return u


class EncoderJump(_Wrapped):
    """From step `at` on, `encoder` reads `counts` counts more than it should (a miscount)."""

    def __init__(self, plant: Plant, at: int, encoder: str, counts: int):
        super().__init__(plant, at)
        self.i = _encoder(encoder)
        self.offset = counts * ENCODER_RESOLUTION[self.i]

    def _measure(self, y):
        if self.k >= self.at:
            y = y.copy()
            y[self.i] += self.offset
        return y


class FrozenEncoder(_Wrapped):
    """From step `at` on, `encoder` repeats the reading of step `at` - 1 (it stops counting)."""

    def __init__(self, plant: Plant, at: int, encoder: str):
        super().__init__(plant, at)
        self.i = _encoder(encoder)
        self._last = None

    def _measure(self, y):
        if self.k >= self.at and self._last is not None:
            y = y.copy()
            y[self.i] = self._last
        else:
            self._last = float(y[self.i])
        return y


class DroppedMeasurement(_Wrapped):
    """The sample of step `at` is lost: the controller gets the previous one again."""

    def __init__(self, plant: Plant, at: int):
        super().__init__(plant, at)
        self._last = None

    def _measure(self, y):
        if self.k == self.at and self._last is not None:
            return self._last.copy()
        self._last = y.copy()
        return y


class DroppedCommand(_Wrapped):
    """The command of step `at` is lost: the drive holds the previous command one more
    sample."""

    def __init__(self, plant: Plant, at: int):
        super().__init__(plant, at)
        self._last = 0.0

    def _command(self, u):
        if self.k == self.at:
            return self._last
        self._last = u
        return u


class ActuatorSaturation(_Wrapped):
    """From step `at` on the drive delivers at most `limit` [rad/s^2] (a weaker or overheated
    drive): commands beyond it are clipped before the drive's own limit and lag."""

    def __init__(self, plant: Plant, at: int, limit: float):
        super().__init__(plant, at)
        if not limit > 0:
            raise ValueError(f"limit: expected an acceleration > 0 rad/s^2, got {limit}")
        self.limit = float(limit)

    def _command(self, u):
        if self.k >= self.at:
            return min(max(u, -self.limit), self.limit)
        return u


def scaled_params(params: Params, factor: float, names: tuple[str, ...]) -> Params:
    """The parameter file a user got wrong: the named fields times `factor`."""
    return params.replace(**{n: getattr(params, n) * factor for n in names})


def swapped_trajectory(trajectories: dict, slot: int, other: int) -> dict:
    """Transition `slot`'s trajectory replaced by transition `other`'s (a file mix-up)."""
    if slot not in trajectories or other not in trajectories:
        raise RdipError(
            f"no trajectory for transition {slot if slot not in trajectories else other}"
        )
    return {**trajectories, slot: trajectories[other]}
