"""Adaptive tracking: the estimator also estimates the rig's parameter errors along each
transition, and the law compensates them (docs/reference/feedback.md#adaptive-tracking).

Why: with every parameter a few per cent off, the feedforward is wrong by a force the LQ
tracking can only fight as an unknown disturbance; most of the tour's failures at +-5 % are
the arm drifting ~1 rad (1 sigma) in transitions 3 and 7 while it does. Yet the error has a
known shape: dx_{k+1} = A_d dx_k + B_d du_k + G_k e with G_k = dt df/dp diag(p) at the
reference (rdip.feedback.sensitivity) and e (n_p,) the constant relative parameter errors.

Along a transition the errors that matter span few directions: e ~ V c with V (n_p, n_dir) the
top right singular vectors of the closed-loop sensitivity of (theta, alpha, beta). The Kalman
filter then runs on z = [dx (6); c (n_dir)] with c constant (a small random walk), starting
from the prior c ~ +-`level` uniform (variance level^2 / 3 per direction, V orthonormal), and
the LQ law gains a term on c from the same Riccati recursion extended by c (uncontrollable, so
the gain on dx is the tracking gain unchanged):

    u = u* - K dx_hat - K_c c_hat,   [K, K_c] from P_k of z_{k+1} = [[A_d, G_k V], [0, I]] z.

Everything is a precomputed table per step, as for the rest of the schedule: G_k V (7, n_dir),
K_c (n_dir,) and the filter's update gain (6 + n_dir, 3). The holds at an equilibrium do not
depend on the parameters (G = 0 there): the estimate restarts from the prior at every
transition.

With `bound` > 0 the estimate is projected onto the ball |c| <= bound after every update (the
standard projection of adaptive control): c then stays where parameter errors of the size the
design is for put it (V orthonormal, so |c| <= |e|), whatever else the innovations see. An
unknown command delay is such an error: the filter reads it as parameter errors, c runs to
0.3-1.9 in the transitions it upsets (0.05-0.4 for any one parameter 10 % off), and the
compensation, an integral action of the innovations, then erodes the loop's delay margin
(docs/reference/feedback.md#adaptive-tracking).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rdip.core.model import NX
from rdip.core.params import Params
from rdip.feedback.estimator import NE
from rdip.feedback.sensitivity import closed_loop_sensitivity, parameter_jacobians
from rdip.feedforward.trajectory import Trajectory

C_WALK = 1e-5  # per sample: the parameter directions' random walk (std), a drift of ~1e-5 / ms


@dataclass(frozen=True)
class AdaptiveSettings:
    """What the design says (the design's [estimator] section): `n_dir` parameter directions, the
    prior `level` (relative, +-), the filter's `rate_noise` (3,) [rad/s] on the rates along
    the transitions; the tracking weights `Q` (7, 7), `R` and `terminal_scale` the law's gain
    on c is designed with (those of the tracking gains)."""

    n_dir: int
    level: float
    rate_noise: tuple[float, float, float]
    Q: np.ndarray
    R: float
    terminal_scale: float
    bound: float = 0.0  # > 0: c is projected onto |c| <= bound after each update (0: no bound)


@dataclass(frozen=True)
class AdaptiveTables:
    """One transition's adaptive tables (n steps): `V` (n_p, n_dir) the parameter directions,
    `G` (n, 7, n_dir) dx_{k+1} per unit c, `K_c` (n, n_dir) the law's gain on c [rad/s^2],
    `L` (n, 6 + n_dir, 3) the filter's update gains (`L_c` = its rows on c); `bound`: the
    radius c is projected into after each update (0: none)."""

    V: np.ndarray
    G: np.ndarray
    K_c: np.ndarray
    L: np.ndarray
    bound: float = 0.0

    def __post_init__(self) -> None:
        # Plain per-step rows for the 1 kHz loop (cheaper than slicing NumPy each step).
        object.__setattr__(self, "L_c", np.ascontiguousarray(self.L[:, NE:, :]))

    @property
    def n_dir(self) -> int:
        return self.V.shape[1]

    def project(self, c: np.ndarray) -> np.ndarray:
        """c (n_dir,) projected onto |c| <= bound (c itself when inside or unbounded); the
        compiled controllers compute the same, in the same order."""
        if self.bound > 0.0:
            nc = math.sqrt(float(c @ c))
            if nc > self.bound:
                return c * (self.bound / nc)
        return c


def parameter_directions(
    traj: Trajectory, params: Params, K: np.ndarray, Ad: np.ndarray, Bd: np.ndarray, n_dir: int
) -> np.ndarray:
    """V (n_p, n_dir): the parameter-error directions that move the measured angles most in the
    closed loop along `traj` (orthonormal columns)."""
    X = closed_loop_sensitivity(traj, params, K, Ad, Bd)[:, :3, :].reshape(-1, params.vector().size)
    _, _, Vt = np.linalg.svd(X, full_matrices=False)
    return Vt[:n_dir].T.copy()


def compensation_gains(
    Ad: np.ndarray,
    Bd: np.ndarray,
    G: np.ndarray,
    Q: np.ndarray,
    R: float,
    H_d: np.ndarray,
    dt: float,
) -> np.ndarray:
    """K_c (n, n_dir): the LQ gain on c of the recursion of `rdip.feedback.tracking` extended
    by the constant c (weights Q dt on dx, R dt on u, P_n = H_d on dx)."""
    n, nd = G.shape[0], G.shape[2]
    nz = NX + nd
    P = np.zeros((nz, nz))
    P[:NX, :NX] = H_d
    Qz = np.zeros((nz, nz))
    Qz[:NX, :NX] = Q * dt
    F = np.eye(nz)
    b = np.zeros(nz)
    Kc = np.empty((n, nd))
    for k in range(n - 1, -1, -1):
        F[:NX, :NX], F[:NX, NX:] = Ad[k], G[k]
        b[:NX] = Bd[k]
        PB = P @ b
        Kk = (PB @ F) / (R * dt + b @ PB)
        P = Qz + F.T @ P @ F - np.outer(F.T @ PB, Kk)
        P = 0.5 * (P + P.T)
        Kc[k] = Kk[NX:]
    return Kc


def adaptive_kalman(
    Ad: np.ndarray,
    G: np.ndarray,
    W: np.ndarray,
    V: np.ndarray,
    S0: np.ndarray,
    level: float,
) -> np.ndarray:
    """The update gains (n, 6 + n_dir, 3) of the filter on [dx; c] along Ad (n, 7, 7),
    G (n, 7, n_dir), with the process noise W (6, 6) on dx, measurement noise V (3, 3), the
    prior S0 (6, 6) on dx and c ~ +-level uniform; the same ordering as rdip.feedback.estimator.tracking_kalman (gain j updates the
    prediction made with Ad[j-1])."""
    n, nd = G.shape[0], G.shape[2]
    nz = NE + nd
    C = np.zeros((3, nz))
    C[0, 0] = C[1, 1] = C[2, 2] = 1.0
    S = np.zeros((nz, nz))
    S[:NE, :NE] = S0
    S[NE:, NE:] = np.eye(nd) * level**2 / 3
    Wz = np.zeros((nz, nz))
    Wz[:NE, :NE] = W
    Wz[NE:, NE:] = np.eye(nd) * C_WALK**2
    F = np.eye(nz)
    L = np.empty((n, nz, 3))
    eye = np.eye(nz)
    for j in range(n):
        Lj = S @ C.T @ np.linalg.inv(C @ S @ C.T + V)
        L[j] = Lj
        S = (eye - Lj @ C) @ S
        F[:NE, :NE], F[:NE, NE:] = Ad[j, :NE, :NE], G[j, :NE]
        S = F @ S @ F.T + Wz
        S = 0.5 * (S + S.T)
    return L


def adaptive_tables(
    traj: Trajectory,
    params: Params,
    K: np.ndarray,
    Ad: np.ndarray,
    Bd: np.ndarray,
    Q: np.ndarray,
    R: float,
    H_d: np.ndarray,
    W: np.ndarray,
    V_meas: np.ndarray,
    S0: np.ndarray,
    n_dir: int,
    level: float,
    dt: float,
    bound: float = 0.0,
) -> AdaptiveTables:
    """The adaptive tables of one transition flown with the gains K (n, 7) on the ZOH model
    Ad (n, 7, 7), Bd (n, 7) (see the module docstring); `bound`: AdaptiveTables'."""
    n = K.shape[0]
    V = parameter_directions(traj, params, K, Ad, Bd, n_dir)
    F = parameter_jacobians(traj, params, (np.arange(n) + 0.5) * dt)
    G = dt * (F * params.vector()[None, None, :]) @ V
    Kc = compensation_gains(Ad, Bd, G, Q, R, H_d, dt)
    L = adaptive_kalman(Ad, G, W, V_meas, S0, level)
    return AdaptiveTables(V, G, Kc, L, bound)
