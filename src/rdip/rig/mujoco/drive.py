"""The kinematic arm drive: the arm torque that makes theta_ddot equal a prescribed u, exactly.

MuJoCo's joint-space equations of motion are

    M(q) q_ddot = qfrc_passive - qfrc_bias + qfrc_actuator,      q = (theta, alpha, beta),

with qfrc_actuator = (tau, 0, 0) (only the arm is actuated; the pendulum joints carry their
damping in qfrc_passive). Prescribing q_ddot_0 = u leaves three unknowns (tau, alpha_ddot,
beta_ddot) and three linear equations. Rows 1-2 give the pendulum accelerations,

    M[1:, 1:] q_ddot[1:] = f[1:] - M[1:, 0] u,        f = qfrc_passive - qfrc_bias,

and row 0 the torque, tau = M[0, :] q_ddot - f[0]. Fed back as the motor's ctrl, MuJoCo's own
forward dynamics then reproduces theta_ddot = u to rounding (tests/test_mujoco_drive.py).

`arm_torque` is called from MuJoCo's control callback, which MuJoCo runs at every stage of
every integrator step after the position and velocity stages (M, qfrc_bias, qfrc_passive are
current for that stage's state), so the prescription holds inside each RK4 step, not only at
its start.
"""

from __future__ import annotations

import numpy as np


def arm_torque(m, d, u: float, M: np.ndarray) -> float:
    """Arm torque [N m] giving theta_ddot = u [rad/s^2] at the state in `d`.

    `M` is a (3, 3) float scratch array (filled with the dense mass matrix). Requires the
    position and velocity stages of `d` to be current (inside the control callback, or after
    mj_forward)."""
    import mujoco

    mujoco.mj_fullM(m, d, M)
    f0, f1, f2 = (d.qfrc_passive - d.qfrc_bias).tolist()
    m00, m01, m02 = M[0].tolist()
    m11, m12, m22 = M[1, 1], M[1, 2], M[2, 2]
    r1 = f1 - M[1, 0] * u
    r2 = f2 - M[2, 0] * u
    det = m11 * m22 - m12 * m12
    a_dd = (m22 * r1 - m12 * r2) / det
    b_dd = (m11 * r2 - m12 * r1) / det
    return float(m00 * u + m01 * a_dd + m02 * b_dd - f0)


def forward_accelerations(m, d, x: np.ndarray, u: float) -> np.ndarray:
    """MuJoCo's q_ddot (3,) = (theta_ddot, alpha_ddot, beta_ddot) [rad/s^2] at state x (7,)
    with the arm driven at theta_ddot = u: sets qpos/qvel, runs mj_forward with the drive
    installed as the control callback for that call only."""
    import mujoco

    motor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "arm_motor")
    M = np.zeros((3, 3))
    x = np.asarray(x, dtype=float)
    d.qpos[:] = x[:3]
    d.qvel[:] = x[3:6]
    d.act[:] = u  # a lag actuator's activation, if present, is the current u_actual

    def control(mm, dd):
        if mm is m:
            dd.ctrl[motor] = arm_torque(mm, dd, u, M)

    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(control)
    try:
        mujoco.mj_forward(m, d)
    finally:
        mujoco.set_mjcb_control(previous)
    return d.qacc.copy()
