"""The built-in simulated rig: the one model integrated over each 1 kHz sample, behind the
actuator and encoders of a `PlantProfile`.

The plant integrates the model with its own parameters (which may differ from the
controller's) by RK4 (`rdip.core.integrate.rk4`) over each sample in `profile.substeps` steps;
with an actuator lag the delivered acceleration is an eighth state integrated with the others.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from rdip.core.compiled import native
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.integrate import rk4
from rdip.core.model import NX, symbolic
from rdip.core.params import Params
from rdip.rig.plant import PlantProfile, read_encoders


@functools.cache
def _step_function(substeps: int, with_lag: bool) -> ca.Function:
    """One sample: (x_aug (8), u_cmd, p (19), lag) -> x_aug; x_aug = [x (7), u_actual]."""
    f = symbolic().f
    xa = ca.SX.sym("xa", NX + 1)
    uc = ca.SX.sym("u_cmd")
    p = ca.SX.sym("p", symbolic().p.shape[0])
    tau = ca.SX.sym("tau")

    def rhs(z, _s):
        if with_lag:
            return ca.vertcat(f(z[:NX], z[NX], p), (uc - z[NX]) / tau)
        return ca.vertcat(f(z[:NX], uc, p), 0)

    z0 = xa if with_lag else ca.vertcat(xa[:NX], uc)
    return ca.Function("plant_step", [xa, uc, p, tau], [rk4(rhs, z0, SAMPLE_PERIOD, substeps)])


@functools.cache
def _fast_step(substeps: int, with_lag: bool):
    """The plant step as native code (rdip.core.compiled), or the interpreted Function."""
    fn = _step_function(substeps, with_lag)
    fast = native(fn)
    if fast is not None:
        return fast
    return lambda *args: np.asarray(fn(*args)).ravel()


class SimulatedRig:
    """The built-in plant (a `rdip.rig.plant.Plant`). `state` (7,) true state; `u_actual` what
    the arm really accelerates at [rad/s^2]."""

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
