"""LQ hold at an equilibrium: continuous LQR and its exact 1 kHz zero-order-hold counterpart.

The 7-state linearisation includes the integral of theta, so the hold removes steady arm offsets.
Weights (docs/reference/feedback.md justifies them by closed-loop poles and margins):

    Q_hold = diag(10, 300, 500, 1, 10, 40, 10),  R_hold = 1

The discrete design uses the exact ZOH discretisation (`rdip.feedback.discretize.zoh`) and
the sampled cost Q dt, R dt, so that its Riccati matrix converges to the continuous one as dt -> 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are, solve_discrete_are

from rdip.core.equilibria import Equilibrium
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import NX, linearize
from rdip.core.params import Params
from rdip.feedback.discretize import zoh

Q_HOLD = np.diag([10.0, 300.0, 500.0, 1.0, 10.0, 40.0, 10.0])
R_HOLD = np.array([[1.0]])


@dataclass(frozen=True)
class HoldGains:
    """LQ hold at one EP. K: (1, 7), u = u_ep - K (x - x_ep); P: (7, 7) Riccati matrix.
    `poles_c` continuous closed-loop poles [1/s]; `poles_d` discrete closed-loop poles (|z|<1)."""

    equilibrium: Equilibrium
    A: np.ndarray
    B: np.ndarray
    K_c: np.ndarray
    P_c: np.ndarray
    K_d: np.ndarray
    P_d: np.ndarray
    poles_c: np.ndarray
    poles_d: np.ndarray
    dt: float


def hold_gains(
    ep: Equilibrium,
    params: Params | None = None,
    Q: np.ndarray = Q_HOLD,
    R: np.ndarray = R_HOLD,
    dt: float = SAMPLE_PERIOD,
) -> HoldGains:
    """Continuous and discrete infinite-horizon LQR on the 7-state linearisation at `ep`."""
    A, B = linearize(ep.state[:NX], 0.0, params)
    P_c = solve_continuous_are(A, B, Q, R)
    K_c = np.linalg.solve(R, B.T @ P_c)
    Ad, Bd = zoh(A, B, dt)
    Qd, Rd = Q * dt, R * dt
    P_d = solve_discrete_are(Ad, Bd, Qd, Rd)
    K_d = np.linalg.solve(Rd + Bd.T @ P_d @ Bd, Bd.T @ P_d @ Ad)
    return HoldGains(
        ep,
        A,
        B,
        K_c,
        P_c,
        K_d,
        P_d,
        np.linalg.eigvals(A - B @ K_c),
        np.linalg.eigvals(Ad - Bd @ K_d),
        dt,
    )


def loop_margins(design: HoldGains, n_freq: int = 6000) -> dict:
    """Margins of the continuous loop broken at the plant input, L(jw) = K (jwI - A)^-1 B:
    the return difference min |1 + L| (>= 1 guarantees 60 deg phase margin and gain margin
    [1/2, inf)), the phase margin [deg] at the smallest crossing |L| = 1, and the delay margin
    [s] = phase margin / crossover frequency (what a 1-sample computation delay eats)."""
    w = np.logspace(-2, 4, n_freq)
    A, B, K = design.A, design.B, design.K_c
    eye = np.eye(A.shape[0])
    L = np.array([(K @ np.linalg.solve(1j * wi * eye - A, B))[0, 0] for wi in w])
    mag = np.abs(L)
    crossings = np.flatnonzero(np.diff(np.sign(mag - 1)))
    pms = [(180 - abs(np.degrees(np.angle(L[i]))), w[i]) for i in crossings]
    pm, wc = min(pms) if pms else (float("inf"), float("nan"))
    return {
        "min_return_difference": float(np.abs(1 + L).min()),
        "phase_margin_deg": float(pm),
        "crossover_rad_s": float(wc),
        "delay_margin_s": float(np.radians(pm) / wc),
    }
