"""Initial guesses for collocation, as (P, 8) arrays on a transcription's points.

straight_line: the paper's guess, states linear between the boundary states, u = 0.
seeded:        a smooth, kinematically consistent random tour: each angle is the straight line
               plus a random sum of sin(j pi s) bumps (zero at both ends), its rates are the exact
               derivatives and u = theta_ddot; drawn from a seeded numpy Generator.
resampled:     an earlier trajectory (any interpolant) evaluated on new points, with time
               stretched to the new duration (for refinement and continuation).
"""

from __future__ import annotations

import numpy as np

from rdip.core.model import NX
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import NW, Transcription


def straight_line(problem: TransitionProblem, tr: Transcription, n_segments: int) -> np.ndarray:
    P = tr.n_points(n_segments)
    s = np.linspace(0.0, 1.0, P)[:, None]
    guess = np.zeros((P, NW))
    guess[:, :NX] = (1 - s) * problem.x0 + s * problem.xT
    return guess


def seeded(
    problem: TransitionProblem,
    tr: Transcription,
    n_segments: int,
    rng: np.random.Generator,
    n_modes: int = 3,
) -> np.ndarray:
    """A random smooth guess within about 80 % of the theta and theta_dot limits."""
    P = tr.n_points(n_segments)
    T = problem.T
    s = np.linspace(0.0, 1.0, P)
    lim = problem.limits
    j = np.arange(1, n_modes + 1)
    angles = np.empty((P, 3))
    rates = np.empty((P, 3))
    accel = np.empty(P)
    scale = np.array([0.6 * lim.theta_max, 1.5, 1.5])
    for i in range(3):
        coef = rng.uniform(-1, 1, n_modes) * scale[i] / j
        base = (1 - s) * problem.x0[i] + s * problem.xT[i]
        angles[:, i] = base + np.sin(np.outer(s, j) * np.pi) @ coef
        rates[:, i] = (problem.xT[i] - problem.x0[i]) / T + (
            np.cos(np.outer(s, j) * np.pi) @ (coef * j * np.pi / T)
        )
        if i == 0:
            accel = -(np.sin(np.outer(s, j) * np.pi) @ (coef * (j * np.pi / T) ** 2))
    # Keep the arm rate inside its limit: scale theta's bumps down if needed.
    peak = np.max(np.abs(rates[:, 0]))
    if peak > 0.8 * lim.theta_dot_max:
        f = 0.8 * lim.theta_dot_max / peak
        angles[:, 0] *= f
        rates[:, 0] *= f
        accel *= f
    guess = np.zeros((P, NW))
    guess[:, 0:3] = angles
    guess[:, 3:6] = rates
    guess[:, 6] = np.concatenate(
        [[0.0], np.cumsum(np.diff(s) * T * (angles[1:, 0] + angles[:-1, 0]) / 2)]
    )
    guess[:, NX] = np.clip(accel, -lim.u_max, lim.u_max)
    guess[0, :NX], guess[-1, :NX] = problem.x0, problem.xT
    return guess


def resampled(traj: Trajectory, tr: Transcription, n_segments: int, T: float) -> np.ndarray:
    """`traj` on the points of `tr` with N = n_segments over duration T (time scaled by T/traj.T;
    rates scaled accordingly)."""
    scale = traj.T / T
    tq = tr.point_times(T, n_segments) * scale
    x = traj.state(tq)
    x[:, 3:6] *= scale
    x[:, 6] /= scale
    u = traj.input(tq) * scale**2
    return np.column_stack([x, u])
