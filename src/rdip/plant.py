"""A hardware-faithful simulated rig: 1 kHz sample-and-hold, encoders, actuator, mismatch.

The plant integrates the one model (its own parameters, which may differ from the
controller's) with RK4 over each 1 ms sample in `substeps` steps. The inner acceleration loop of
the motor is optionally a first-order lag with time constant `lag` [s] and a saturation
`accel_limit` [rad/s^2] on what it can deliver. Encoders quantise the three angles to
2 pi / CPR (20,000 / 8,192 / 4,096 CPR), optionally with Gaussian noise, all drawn from a seeded
numpy Generator. The computation delay lives in the experiment loop (the controller's output is
applied one sample later).

Profiles:
    ideal  exact model, no quantisation, no delay, no lag, no noise
    rig    quantisation, one-sample delay, 3 ms actuator lag, 120 rad/s^2 actuator saturation,
           every physical parameter perturbed uniformly within +-3 % (seeded)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

from rdip.model import NX, symbolic
from rdip.params import Params

DT = 1e-3
ENCODER_CPR = (20000, 8192, 4096)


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
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(
            f"unknown profile {name!r} (expected one of {', '.join(PROFILES)})"
        ) from None


def perturbed_params(params: Params, fraction: float, rng: np.random.Generator) -> Params:
    """Every physical parameter (not g) scaled by an independent uniform factor in
    [1 - fraction, 1 + fraction]; redrawn until the inertia tensors stay physical."""
    if fraction <= 0:
        return params
    from rdip.errors import ParamsError

    for _ in range(1000):
        values = {
            n: v * (1 + rng.uniform(-fraction, fraction)) if n != "g" else v
            for n, v in params.as_dict().items()
        }
        try:
            return Params(**values)
        except ParamsError:
            continue
    raise RuntimeError("could not draw physical parameters within the mismatch")


@functools.cache
def _step_function(substeps: int, with_lag: bool) -> ca.Function:
    """One sample: (x_aug (8), u_cmd, p (19), lag) -> x_aug; x_aug = [x (7), u_actual]."""
    f = symbolic().f
    xa = ca.SX.sym("xa", NX + 1)
    uc = ca.SX.sym("u_cmd")
    p = ca.SX.sym("p", symbolic().p.shape[0])
    tau = ca.SX.sym("tau")

    def rhs(z):
        if with_lag:
            return ca.vertcat(f(z[:NX], z[NX], p), (uc - z[NX]) / tau)
        return ca.vertcat(f(z[:NX], uc, p), 0)

    h = DT / substeps
    z = xa if with_lag else ca.vertcat(xa[:NX], uc)
    for _ in range(substeps):
        k1 = rhs(z)
        k2 = rhs(z + h / 2 * k1)
        k3 = rhs(z + h / 2 * k2)
        k4 = rhs(z + h * k3)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("plant_step", [xa, uc, p, tau], [z])


_COUNT = np.array([2 * np.pi / c for c in ENCODER_CPR])


def read_encoders(angles: np.ndarray, profile: PlantProfile, rng: np.random.Generator):
    """What the encoders report for the true angles (theta, alpha, beta) [rad]: optional
    Gaussian noise, then quantisation to 2 pi / CPR. Shared by every plant."""
    y = np.array(angles, dtype=float)
    if profile.noise_std > 0:
        y = y + rng.normal(0.0, profile.noise_std, 3)
    if profile.quantise:
        y = np.round(y / _COUNT) * _COUNT
    return y


@functools.cache
def _fast_step(substeps: int, with_lag: bool):
    """The plant step as native code (rdip.compiled), or the interpreted Function."""
    from rdip.compiled import native

    fn = _step_function(substeps, with_lag)
    fast = native(fn)
    if fast is not None:
        return fast
    return lambda *args: np.asarray(fn(*args)).ravel()


class SimulatedRig:
    """The plant. `state` (7,) true state; `u_actual` what the arm really accelerates at."""

    def __init__(
        self, params: Params, profile: PlantProfile, x0: np.ndarray, rng: np.random.Generator
    ):
        self.params = params
        self.profile = profile
        self.rng = rng
        self._p = params.vector()
        self._fn = _fast_step(profile.substeps, profile.lag > 0)
        self._z = np.append(np.asarray(x0, dtype=float), 0.0)

    @property
    def state(self) -> np.ndarray:
        return self._z[:NX].copy()

    @property
    def u_actual(self) -> float:
        return float(self._z[NX])

    def measure(self) -> np.ndarray:
        """Encoder angles (theta, alpha, beta) [rad] of the current state."""
        return read_encoders(self._z[:3], self.profile, self.rng)

    def step(self, u_cmd: float) -> None:
        """Hold u_cmd for one sample (after the actuator's saturation and lag)."""
        u = float(np.clip(u_cmd, -self.profile.accel_limit, self.profile.accel_limit))
        self._z = self._fn(self._z, u, self._p, max(self.profile.lag, 1e-9))
        if self.profile.lag <= 0:
            self._z[NX] = u


def with_profile_params(params: Params, profile: PlantProfile, rng: np.random.Generator) -> Params:
    """The plant's own parameters under the profile's mismatch."""
    return perturbed_params(params, profile.mismatch, rng)
