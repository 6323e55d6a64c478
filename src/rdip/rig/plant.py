"""What every plant is and what separates a simulated rig from the ideal model.

`Plant` is the protocol the experiment loop flies: the built-in rig (`rdip.rig.simulated`), the
MuJoCo rig (`rdip.rig.mujoco`) and, later, a real rig behind a link all offer it.

`PlantProfile` says how hardware-faithful a simulated plant is: the inner acceleration loop of
the motor as a first-order lag with time constant `lag` [s] and a saturation `accel_limit`
[rad/s^2]; encoders quantised to 2 pi / CPR (`rdip.core.hardware`), optionally with Gaussian
noise, drawn from a seeded numpy Generator; the computation delay of the controller in samples
(applied by the experiment loop); and the mismatch of the plant's parameters.

Profiles:
    ideal  exact model, no quantisation, no delay, no lag, no noise
    rig    quantisation, one-sample delay, 3 ms actuator lag, 120 rad/s^2 actuator saturation,
           every physical parameter perturbed uniformly within +-3 % (seeded)
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import numpy as np

from rdip.core.errors import ParamsError, RdipError, choose
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.core.params import Params


@runtime_checkable
class Plant(Protocol):
    """A rig the controller can fly, one 1 kHz sample at a time."""

    @property
    def state(self) -> np.ndarray:
        """The true state (7,) [rad, rad/s, rad s] (what a simulation knows; logged only)."""
        ...

    @property
    def u_actual(self) -> float:
        """The arm acceleration the actuator delivers now [rad/s^2]."""
        ...

    def measure(self) -> np.ndarray:
        """The encoder angles (theta, alpha, beta) [rad] of the current sample, shape (3,)."""
        ...

    def step(self, u_cmd: float) -> None:
        """Hold the arm acceleration command u_cmd [rad/s^2] for one sample."""
        ...


@dataclass(frozen=True)
class PlantProfile:
    """What separates the simulated rig from the ideal model."""

    name: str
    quantise: bool = False
    delay_steps: int = 0
    lag: float = 0.0
    accel_limit: float = np.inf
    noise_std: float = 0.0
    mismatch: float = 0.0
    substeps: int = 4

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


PROFILES = {
    "ideal": PlantProfile("ideal"),
    "rig": PlantProfile(
        "rig", quantise=True, delay_steps=1, lag=0.003, accel_limit=120.0, mismatch=0.03
    ),
}


def get_profile(name: str) -> PlantProfile:
    return choose(PROFILES, name, "profile")


def perturbed_params(params: Params, fraction: float, rng: np.random.Generator) -> Params:
    """Every physical parameter (not g) scaled by an independent uniform factor in
    [1 - fraction, 1 + fraction]; redrawn until the inertia tensors stay physical."""
    if fraction <= 0:
        return params
    for _ in range(1000):
        values = {
            n: v * (1 + rng.uniform(-fraction, fraction)) if n != "g" else v
            for n, v in params.as_dict().items()
        }
        try:
            return Params(**values)
        except ParamsError:
            continue
    raise RdipError(f"could not draw physical parameters within +-{100 * fraction:g} %")


def read_encoders(angles: np.ndarray, profile: PlantProfile, rng: np.random.Generator):
    """What the encoders report for the true angles (theta, alpha, beta) [rad]: optional
    Gaussian noise, then quantisation to 2 pi / CPR. Shared by every simulated plant."""
    y = np.array(angles, dtype=float)
    if profile.noise_std > 0:
        y = y + rng.normal(0.0, profile.noise_std, 3)
    if profile.quantise:
        y = np.round(y / ENCODER_RESOLUTION) * ENCODER_RESOLUTION
    return y
