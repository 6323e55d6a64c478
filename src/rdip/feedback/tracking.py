"""Time-varying LQ tracking along a feedforward trajectory (docs/reference/feedback.md).

Sign convention everywhere: u = u*(t) - K(t) (x - x*(t)).

Continuous: the differential Riccati equation
    -P' = A'P + PA - P B R^-1 B' P + Q,   P(T) = H,   K(t) = R^-1 B(t)' P(t),
integrated backwards (RK4, 4 steps per millisecond, checked against SciPy's DOP853 at rtol 1e-10
in the tests) with A(t), B(t) the model's Jacobians on the trajectory's transcription-consistent
interpolant; K sampled at 1 kHz.

Discrete (what the 1 kHz controller runs): on the grid t_k = k dt, the exact ZOH discretisation
(A_d,k, B_d,k) of the Jacobians at the interval midpoint, and the recursion
    P_k = Q dt + A_d' P_k+1 A_d - A_d' P_k+1 B_d (R dt + B_d' P_k+1 B_d)^-1 B_d' P_k+1 A_d,
    K_k = (R dt + B_d' P_k+1 B_d)^-1 B_d' P_k+1 A_d,   P_M = H_d.
Default H: the hold LQR's Riccati matrix at the target equilibrium (continuous P_c for the DRE,
discrete P_d for the recursion), so the hand-over to the hold is smooth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.integrate import rk4
from rdip.core.model import NX, linearize
from rdip.core.params import Params
from rdip.feedback.discretize import zoh
from rdip.feedforward.trajectory import Trajectory

Q_TRACK = np.diag([1.0, 300.0, 500.0, 1.0, 1.0, 1.0, 1.0])
R_TRACK = np.array([[1.0]])


@dataclass(frozen=True)
class TrackingGains:
    """Gains along one transition on the grid t_k = k dt, k = 0..M (M = T / dt).

    K_d: (M, 7) discrete gains for the interval [t_k, t_k+1); Ad: (M, 7, 7); Bd: (M, 7);
    P_d_max_eig: (M+1,) largest eigenvalue of the discrete P_k. K_c: (M+1, 7) continuous gains at
    t_k (None when not computed); P_c_max_eig likewise."""

    dt: float
    t: np.ndarray
    K_d: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    P_d_max_eig: np.ndarray
    K_c: np.ndarray | None
    P_c_max_eig: np.ndarray | None

    def spikes(self) -> dict:
        """Where the gains peak: max |K| and max eig P over t, with their times [s]."""
        kd = np.abs(self.K_d).max(axis=1)
        out = {
            "max_abs_K_d": float(kd.max()),
            "t_max_abs_K_d": float(self.t[int(kd.argmax())]),
            "max_eig_P_d": float(self.P_d_max_eig.max()),
            "t_max_eig_P_d": float(self.t[int(self.P_d_max_eig.argmax())]),
        }
        if self.K_c is not None:
            kc = np.abs(self.K_c).max(axis=1)
            out.update(
                {
                    "max_abs_K_c": float(kc.max()),
                    "t_max_abs_K_c": float(self.t[int(kc.argmax())]),
                    "max_eig_P_c": float(self.P_c_max_eig.max()),
                }
            )
        return out


def discrete_tracking(
    traj: Trajectory,
    params: Params,
    H_d: np.ndarray,
    dt: float = SAMPLE_PERIOD,
    Q: np.ndarray = Q_TRACK,
    R: np.ndarray = R_TRACK,
):
    """The discrete recursion; returns (t (M+1,), K (M, 7), Ad, Bd, max eig P (M+1,))."""
    M = int(round(traj.T / dt))
    t = np.minimum(np.arange(M + 1) * dt, traj.T)
    mid = (np.arange(M) + 0.5) * dt
    A, B = linearize(traj.state(mid), traj.input(mid), params)
    Ad, Bd = zoh(A, B, dt)
    Qd, Rd = Q * dt, R * dt
    P = H_d.copy()
    K = np.empty((M, NX))
    eig = np.empty(M + 1)
    eig[M] = np.linalg.eigvalsh(P)[-1]
    for k in range(M - 1, -1, -1):
        a, b = Ad[k], Bd[k]
        PB = P @ b
        S = Rd + b.T @ PB
        Kk = np.linalg.solve(S, PB.T @ a)
        P = Qd + a.T @ P @ a - a.T @ PB @ Kk
        P = 0.5 * (P + P.T)
        K[k] = Kk[0]
        eig[k] = np.linalg.eigvalsh(P)[-1]
    return t, K, Ad, Bd[:, :, 0], eig


def continuous_tracking(
    traj: Trajectory,
    params: Params,
    H: np.ndarray,
    t_out: np.ndarray,
    Q: np.ndarray = Q_TRACK,
    R: np.ndarray = R_TRACK,
    method: str = "rk4",
    substeps: int = 4,
    rtol: float = 1e-10,
):
    """Integrate the DRE backwards from P(T) = H; returns (K (len(t_out), 7), max eig P).

    method 'rk4': classical RK4 (`rdip.core.integrate.rk4`) backwards on the 1 kHz grid with
    `substeps` steps per sample, the Jacobians evaluated in one batch on the interpolant at
    every stage time (fast; the tests check it against 'dop853'). method 'dop853': SciPy's adaptive DOP853 with `rtol`
    (the reference; seconds per transition). `t_out` must be the uniform grid 0..T for 'rk4'."""
    Rinv = np.linalg.inv(R)
    if method == "dop853":
        return _dre_dop853(traj, params, H, t_out, Q, Rinv, rtol)
    M = t_out.size - 1
    h = (t_out[1] - t_out[0]) / substeps
    n = M * substeps
    # Stage times of the backward steps from T: t_i = T - i h, t_i - h/2, t_i - h.
    ti = traj.T - np.arange(n + 1) * h
    half = ti[:-1] - h / 2
    tq = np.clip(np.concatenate([ti, half]), 0.0, traj.T)
    A, B = linearize(traj.state(tq), traj.input(tq), params)
    BRB = np.einsum("kij,jl,kml->kim", B, Rinv, B)
    A_i, A_h = A[: n + 1], A[n + 1 :]
    S_i, S_h = BRB[: n + 1], BRB[n + 1 :]

    def f(P, a, s):  # dP/d(tau), tau = T - t running forwards
        AP = a.T @ P
        return AP + AP.T - P @ s @ P + Q

    P = H.copy()
    Ps = np.empty((M + 1, NX, NX))
    Ps[M] = P
    for i in range(n):
        # Stage s = 0, 1/2, 1 of step i sits at t_i, t_i - h/2, t_i+1 (precomputed above).
        def rhs(P, s, i=i):
            if s == 0.0:
                return f(P, A_i[i], S_i[i])
            if s == 1.0:
                return f(P, A_i[i + 1], S_i[i + 1])
            return f(P, A_h[i], S_h[i])

        P = rk4(rhs, P, h)
        P = 0.5 * (P + P.T)
        if (i + 1) % substeps == 0:
            Ps[M - (i + 1) // substeps] = P
    return _gains_from_P(traj, params, Ps, t_out, Rinv)


def _gains_from_P(traj, params, Ps, t_out, Rinv):
    _, B = linearize(traj.state(t_out), traj.input(t_out), params)
    K = np.einsum("ij,kjl,kln->kn", Rinv, np.transpose(B, (0, 2, 1)), Ps)
    eig = np.linalg.eigvalsh(0.5 * (Ps + np.transpose(Ps, (0, 2, 1))))[:, -1]
    return K, eig


def _dre_dop853(traj, params, H, t_out, Q, Rinv, rtol):
    def rhs(t, p):
        P = p.reshape(NX, NX)
        A, B = linearize(traj.state([t])[0], traj.input([t])[0], params)
        return (-(A.T @ P + P @ A - P @ B @ Rinv @ B.T @ P + Q)).ravel()

    sol = solve_ivp(
        rhs, (traj.T, 0.0), H.ravel(), method="DOP853", rtol=rtol, atol=1e-10, t_eval=t_out[::-1]
    )
    if not sol.success:
        raise RuntimeError(f"differential Riccati integration failed: {sol.message}")
    return _gains_from_P(traj, params, sol.y.T[::-1].reshape(-1, NX, NX), t_out, Rinv)


def tracking_gains(
    traj: Trajectory,
    params: Params,
    H_c: np.ndarray,
    H_d: np.ndarray,
    dt: float = SAMPLE_PERIOD,
    continuous: bool = True,
    Q: np.ndarray = Q_TRACK,
    R: np.ndarray = R_TRACK,
) -> TrackingGains:
    """Both designs along `traj` (the knot interpolant) with weights Q (7, 7), R (1, 1).
    `continuous=False` skips the DRE."""
    t, K_d, Ad, Bd, eig_d = discrete_tracking(traj, params, H_d, dt, Q, R)
    K_c = eig_c = None
    if continuous:
        K_c, eig_c = continuous_tracking(traj, params, H_c, t, Q, R)
    return TrackingGains(dt, t, K_d, Ad, Bd, eig_d, K_c, eig_c)
