"""Initial guesses for collocation, as (P, 8) arrays on a transcription's points.

straight_line: the paper's guess, states linear between the boundary states, u = 0.
seeded:        a smooth, kinematically consistent random tour: each angle is the straight line
               plus a random sum of sin(j pi s) bumps (zero at both ends), its rates are the exact
               derivatives and u = theta_ddot; drawn from a seeded numpy Generator.
resampled:     an earlier trajectory (any interpolant) evaluated on new points, with time
               stretched to the new duration (for refinement and continuation).
shooting:      minimum time: random saturated arm accelerations u(t), the pendulums simulated
               under them by the model (so the guess is dynamically consistent), the draws
               landing nearest the end state kept.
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


def shooting(
    problem: TransitionProblem,
    rng: np.random.Generator,
    draws: int,
    T_range: tuple[float, float],
    keep: int,
    n_steps: int = 200,
) -> list[Trajectory]:
    """Minimum-time starts by shooting: `draws` random arm-acceleration profiles over random
    durations in `T_range` [s], the whole model integrated under each (RK4, n_steps steps), and
    the `keep` ones whose end angles and pendulum rates land nearest the end state, as
    trapezoidal trajectories on the simulation grid. Each profile is u_max tanh(a v(s)) (v a
    random sum of 2-7 phase-shifted sines: nearly bang-bang, like minimum-time inputs) plus a
    linear correction that brings theta and theta_dot exactly to their end values; profiles
    breaking the arm's limits by more than a few % are redrawn. Kinematic guesses (`seeded`)
    leave the pendulums' response to the solver, and from them it stopped 12-17 % above the
    best known times of transitions 3, 4 and 7."""
    lim, x0, xT = problem.limits, problem.x0, problem.xT
    s = np.linspace(0.0, 1.0, n_steps + 1)
    Ts, profiles = [], []
    for _ in range(50 * draws):  # acceptance is ~20-60 %; the cap only stops a hopeless case
        if len(profiles) == draws:
            break
        T = rng.uniform(*T_range)
        u = _arm_profile(rng, s, T, lim.u_max, x0, xT)
        th, thd = _double_integral(u, T / n_steps, x0[0], x0[3])
        if (
            np.max(np.abs(u)) <= 1.15 * lim.u_max
            and np.max(np.abs(thd)) <= 1.05 * lim.theta_dot_max
            and np.max(np.abs(th)) <= lim.theta_max
        ):
            Ts.append(T)
            profiles.append(u)
    if not profiles:
        return []
    Ts, U = np.array(Ts), np.array(profiles)
    X = _simulate(problem, Ts, U, n_steps)  # (n_steps + 1, draws, 7)
    err = X[-1] - xT
    score = np.abs(err[:, 1]) + np.abs(err[:, 2]) + 0.1 * (np.abs(err[:, 4]) + np.abs(err[:, 5]))
    score = np.where(np.isfinite(score), score, np.inf)
    return [
        Trajectory.from_knots("trapezoidal", s * Ts[i], X[:, i, :], U[i], problem.params)
        for i in np.argsort(score)[:keep]
        if np.isfinite(score[i])
    ]


def _arm_profile(rng, s, T, u_max, x0, xT) -> np.ndarray:
    """A nearly bang-bang u(s) [rad/s^2] whose theta and theta_dot end at xT's."""
    m = int(rng.integers(2, 8))
    j = np.arange(1, m + 1)
    v = np.sin(np.pi * np.outer(s, j) + rng.uniform(0, 2 * np.pi, m)) @ (
        rng.normal(size=m) / j ** rng.uniform(0, 1)
    )
    u = u_max * np.tanh(rng.uniform(1, 6) * v / (np.max(np.abs(v)) + 1e-12))
    dt = T / (s.size - 1)
    basis = (np.ones_like(s), s - 0.5)
    A = np.array([_double_integral(b, dt, 0.0, 0.0) for b in basis])[:, :, -1].T
    th, thd = _double_integral(u, dt, x0[0], x0[3])
    a = np.linalg.solve(A, [xT[0] - th[-1], xT[3] - thd[-1]])
    return u + a[0] * basis[0] + a[1] * basis[1]


def _double_integral(u, dt, th0, thd0) -> tuple[np.ndarray, np.ndarray]:
    """theta, theta_dot under u linear between the grid points (exact, as the simulation)."""
    thd = thd0 + np.concatenate([[0.0], np.cumsum((u[1:] + u[:-1]) / 2 * dt)])
    step = thd[:-1] * dt + (2 * u[:-1] + u[1:]) / 6 * dt**2
    return th0 + np.concatenate([[0.0], np.cumsum(step)]), thd


def _simulate(problem: TransitionProblem, Ts, U, n_steps: int) -> np.ndarray:
    """The model under each row of U (linear between the grid points), all runs at once."""
    f, pv = problem.f, problem.params.vector()

    def dynamics(x, u):  # the problem's own dynamics, every run at once
        return np.asarray(f(x.T, u[None, :], pv)).T

    dt = (Ts / n_steps)[:, None]
    x = np.tile(problem.x0, (U.shape[0], 1))
    out = [x]
    with np.errstate(all="ignore"):  # runaway pendulums are scored out, not an error
        for i in range(n_steps):
            u0, u1 = U[:, i], U[:, i + 1]
            um = (u0 + u1) / 2
            k1 = dynamics(x, u0)
            k2 = dynamics(x + dt / 2 * k1, um)
            k3 = dynamics(x + dt / 2 * k2, um)
            k4 = dynamics(x + dt * k3, u1)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[:, 3:6] = np.clip(x[:, 3:6], -100.0, 100.0)  # keeps runaways finite
            out.append(x)
    return np.array(out)
