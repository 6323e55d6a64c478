"""How far the linearised closed loop strays when the rig's parameters are off (the "tube").

Along a transition flown with time-varying LQ gains K_k on the 1 kHz grid, a relative error
e (n_p,) of the physical parameters moves the state by dx_k ~ X_k e, with the sensitivity
X (7, n_p) propagated by

    X_{k+1} = (A_d,k - B_d,k K_k) X_k + dt F_k diag(p),   X_0 = 0,

F_k = df/dp at the reference (the interval midpoint), the same derivative of the one model
(rdip.core.model) the gains come from; g is a constant of nature and is not perturbed. With
every parameter drawn independently and uniformly within +-P, the standard deviation of state
i is P / sqrt(3) * ||X_k[i, :]||. `tube_measure` folds that into one number per trajectory:
the largest |theta*| + 3 sigma_theta over the transition, as a fraction of the theta limit,
plus the pendulums' end-of-transition sigma over the success tolerance; the smaller, the
less the transition depends on an accurate model. It is the rule `candidate = "tube"` of a
design file uses to keep one of several verified feedforward solutions.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import NX, symbolic
from rdip.core.params import Params
from rdip.feedforward.trajectory import Trajectory

# The level the measure is taken at: the accuracy an identification leaves (+-5 %).
TUBE_LEVEL = 0.05
END_TOL = 0.05  # rad: the tour's success tolerance on the pendulums (rdip.experiment.flight.loop)


@functools.cache
def _df_dp() -> ca.Function:
    s = symbolic()
    return ca.Function("rdip_df_dp", [s.x, s.u, s.p], [ca.jacobian(s.f_expr, s.p)])


def parameter_jacobians(traj: Trajectory, params: Params, t: np.ndarray) -> np.ndarray:
    """df/dp (len(t), 7, n_p) at the reference at times t [s], the column of g zeroed."""
    p = params.vector()
    n = t.size
    F = np.asarray(_df_dp().map(n)(traj.state(t).T, traj.input(t).reshape(1, -1), p))
    F = F.reshape(NX, n, p.size).transpose(1, 0, 2).copy()
    F[:, :, Params.index()["g"]] = 0.0
    return F


def closed_loop_sensitivity(
    traj: Trajectory,
    params: Params,
    K: np.ndarray,
    Ad: np.ndarray,
    Bd: np.ndarray,
    dt: float = SAMPLE_PERIOD,
) -> np.ndarray:
    """X (M+1, 7, n_p): d state / d relative parameter error along the transition, for the
    discrete gains K (M, 7) and ZOH model Ad (M, 7, 7), Bd (M, 7) of `rdip.feedback.tracking`."""
    M = K.shape[0]
    F = parameter_jacobians(traj, params, (np.arange(M) + 0.5) * dt)
    G = dt * F * params.vector()[None, None, :]
    X = np.zeros((M + 1, NX, G.shape[2]))
    for k in range(M):
        X[k + 1] = (Ad[k] - np.outer(Bd[k], K[k])) @ X[k] + G[k]
    return X


def state_sigma(X: np.ndarray, level: float = TUBE_LEVEL) -> np.ndarray:
    """(M+1, 7) standard deviation of each state for parameters uniform within +-level."""
    return level / np.sqrt(3.0) * np.linalg.norm(X, axis=2)


def tube_measure(
    traj: Trajectory, theta_max: float, X: np.ndarray, dt: float = SAMPLE_PERIOD
) -> dict:
    """The tube of one transition: `theta` = max (|theta*| + 3 sigma_theta) / theta_max,
    `pendulums` = end-of-transition 3 sigma of alpha and beta over END_TOL, `measure` their
    sum (smaller is more robust); sigmas [rad] alongside."""
    sig = state_sigma(X)
    t = np.minimum(np.arange(X.shape[0]) * dt, traj.T)
    th = np.abs(traj.state(t)[:, 0])
    theta = float(np.max(th + 3 * sig[:, 0]) / theta_max)
    pend = float(3 * max(sig[-1, 1], sig[-1, 2]) / END_TOL)
    return {
        "measure": theta + pend,
        "theta": theta,
        "pendulums": pend,
        "max_sigma_theta_rad": float(sig[:, 0].max()),
        "max_sigma_alpha_rad": float(sig[:, 1].max()),
        "max_sigma_beta_rad": float(sig[:, 2].max()),
    }
