"""`MujocoRig`: the simulated rig with MuJoCo integrating the mechanics.

Same interface as `rdip.rig.simulated.SimulatedRig` (`state`, `u_actual`, `measure()`, `step(u_cmd)`)
and the same profile semantics: the command is scaled by `actuator_gain`, saturated at
`accel_limit`, passes a first-order lag `lag` (a MuJoCo filter actuator's activation,
integrated with the state), and the arm is driven kinematically at that lagged acceleration
(rdip.rig.mujoco.drive). Encoders read (theta, alpha, beta) with the zero offsets drawn at
construction, optional Gaussian noise from the seeded Generator and quantisation to 2 pi / CPR;
the profile's Coulomb friction is added to the MJCF's friction loss (`rig_params`); pushes add
to qvel at their sample. The delays live in the experiment loop, as for the built-in plant.

Integration: MuJoCo's RK4 with timestep SAMPLE_PERIOD / substeps (default: the profile's `substeps`, i.e.
0.25 ms, the built-in plant's RK4 step). RK4 because the pendulums are lightly damped
(c ~ 1e-6 N m s/rad): the semi-implicit Euler integrator is first order and its energy error
per 1 ms step is orders of magnitude larger than the physical damping (docs/reference/mujoco.md), and
the implicit integrators add numerical damping by design.

The integral state int_theta is not a mechanical DOF: it is integrated in closed form over each
sample from the prescribed arm motion (theta_ddot = u_actual, u_actual a first-order lag).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.params import Params
from rdip.rig.mujoco.drive import arm_torque
from rdip.rig.mujoco.mjcf import compile_model
from rdip.rig.plant import (
    PlantProfile,
    apply_pushes,
    encoder_offsets,
    push_table,
    read_encoders,
    rig_params,
)


class MujocoRig:
    """The plant on MuJoCo. `state` (7,) true state; `u_actual` what the arm accelerates at.

    x order = [theta, alpha, beta, theta_dot, alpha_dot, beta_dot, int_theta],
    units [rad, rad, rad, rad/s, rad/s, rad/s, rad s]."""

    def __init__(
        self,
        params: Params,
        profile: PlantProfile,
        x0: np.ndarray,
        rng: np.random.Generator,
        substeps: int | None = None,
        integrator: str = "RK4",
    ):
        self.params = params
        self.profile = profile
        self.rng = rng
        self.substeps = int(substeps or profile.substeps)
        self._lag = float(profile.lag)
        self.model = compile_model(
            rig_params(params, profile),
            timestep=SAMPLE_PERIOD / self.substeps,
            integrator=integrator,
            lag=self._lag,
        )
        self.data = mujoco.MjData(self.model)
        self._motor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, "arm_motor")
        self._lag_id = (
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, "arm_lag")
            if self._lag > 0
            else -1
        )
        self._M = np.zeros((3, 3))
        self._u = 0.0
        x0 = np.asarray(x0, dtype=float)
        self.data.qpos[:] = x0[:3]
        self.data.qvel[:] = x0[3:6]
        self._int_theta = float(x0[6])
        self._offsets = encoder_offsets(profile, rng)
        self._pushes = push_table(profile)
        self._k = 0  # the current sample
        self._push(0)
        mujoco.mj_forward(self.model, self.data)

    # ---- the interface of SimulatedRig ---------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        d = self.data
        return np.concatenate([d.qpos, d.qvel, [self._int_theta]])

    @property
    def u_actual(self) -> float:
        return float(self.data.act[0]) if self._lag > 0 else self._u

    def measure(self) -> np.ndarray:
        """Encoder angles (theta, alpha, beta) [rad] of the current state."""
        return read_encoders(self.data.qpos, self.profile, self.rng, self._offsets)

    def step(self, u_cmd: float) -> None:
        """Hold u_cmd for one 1 ms sample (after the actuator's gain, saturation and lag)."""
        prof = self.profile
        u = float(np.clip(prof.actuator_gain * u_cmd, -prof.accel_limit, prof.accel_limit))
        m, d = self.model, self.data
        th0, thd0 = float(d.qpos[0]), float(d.qvel[0])
        ua0 = self.u_actual
        if self._lag > 0:
            d.ctrl[self._lag_id] = u
        self._u = u
        previous = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self._control)
        try:
            for _ in range(self.substeps):
                mujoco.mj_step(m, d)
        finally:
            mujoco.set_mjcb_control(previous)
        self._int_theta += _arm_integral(th0, thd0, ua0, u, self._lag, SAMPLE_PERIOD)
        self._k += 1
        self._push(self._k)

    # ---- internals -----------------------------------------------------------------------------

    def _push(self, k: int) -> None:
        """The pushes of sample k on qvel (the state's rates 3..5 are qvel 0..2)."""
        if k in self._pushes:
            x = self.state
            apply_pushes(x, self._pushes, k)
            self.data.qvel[:] = x[3:6]

    def _control(self, m, d) -> None:
        """MuJoCo's control callback: at every integrator stage, the arm torque for theta_ddot =
        u_actual of that stage (the filter activation with lag, else the held command)."""
        if m is not self.model:
            return
        ua = float(d.act[0]) if self._lag > 0 else self._u
        d.ctrl[self._motor] = arm_torque(m, d, ua, self._M)


def _arm_integral(th0: float, thd0: float, ua0: float, uc: float, lag: float, h: float) -> float:
    """Integral of theta over [0, h] for theta_ddot = u_a(t), u_a' = (uc - u_a) / lag
    (u_a = uc throughout when lag = 0)."""
    base = th0 * h + thd0 * h**2 / 2 + uc * h**3 / 6
    if lag <= 0:
        return base
    e, tau = ua0 - uc, lag
    # integral of e tau (s - tau (1 - exp(-s / tau))) over [0, h]
    return base + e * tau * (h**2 / 2 - tau * h + tau**2 * (-math.expm1(-h / tau)))
