"""The built-in simulated rig: the one model integrated over each 1 kHz sample, behind the
actuator and encoders of a `PlantProfile`.

The plant integrates the model with its own parameters (which may differ from the
controller's; plus the profile's Coulomb friction, `rdip.rig.plant.rig_params`) by RK4
(`rdip.core.integrate.rk4`) over each sample in `profile.substeps` steps; with an actuator lag
the delivered acceleration is an eighth state integrated with the others. The command is
scaled by the profile's actuator gain and saturated first; the encoders carry zero offsets
drawn once at construction; pushes add to a joint rate at their sample (`rdip.rig.plant`).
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
from rdip.rig.plant import (
    PlantProfile,
    apply_pushes,
    encoder_offsets,
    push_table,
    read_encoders,
    rig_params,
)


@functools.cache
def _step_function(substeps: int, with_lag: bool) -> ca.Function:
    """One sample: (x_aug (8), u_cmd, p (NP), lag) -> x_aug; x_aug = [x (7), u_actual]."""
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
        self._p = rig_params(params, profile).vector()
        self._fn = _fast_step(profile.substeps, profile.lag > 0)
        self._z = np.append(np.asarray(x0, dtype=float), 0.0)
        self._offsets = encoder_offsets(profile, rng)
        self._pushes = push_table(profile)
        self._k = 0  # the current sample
        apply_pushes(self._z, self._pushes, 0)

    @property
    def state(self) -> np.ndarray:
        return self._z[:NX].copy()

    @property
    def u_actual(self) -> float:
        return float(self._z[NX])

    def measure(self) -> np.ndarray:
        """Encoder angles (theta, alpha, beta) [rad] of the current state."""
        return read_encoders(self._z[:3], self.profile, self.rng, self._offsets)

    def step(self, u_cmd: float) -> None:
        """Hold u_cmd for one sample (after the actuator's gain, saturation and lag)."""
        prof = self.profile
        u = float(np.clip(prof.actuator_gain * u_cmd, -prof.accel_limit, prof.accel_limit))
        self._z = self._fn(self._z, u, self._p, max(prof.lag, 1e-9))
        if prof.lag <= 0:
            self._z[NX] = u
        self._k += 1
        apply_pushes(self._z, self._pushes, self._k)
