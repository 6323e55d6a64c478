"""The rounds of the robust solve (rdip.feedforward.robust): frozen gains with a trust
region, or the Riccati form; their starting points on the Hermite-Simpson points."""

from __future__ import annotations

import numpy as np

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.records import Attempt
from rdip.feedforward.robust_nlp import (
    NPT,
    RobustSetup,
    RobustSolution,
    riccati_guess,
    solve_robust_nlp,
)
from rdip.feedforward.robust_rule import (
    TubeFigures,
    _hold,
    measure_tube,
    parameter_directions,
)
from rdip.feedforward.trajectory import Trajectory


def _setup(problem, rule, settings, V, D, rho=0.0, x_ref=None, K=None) -> RobustSetup:
    return RobustSetup(
        V,
        np.asarray(rule.q_track, float),
        rule.r_track,
        _hold(problem, rule).P_c * rule.terminal_scale,
        D,
        (rule.w_max, rule.w_path, rule.w_pend),
        rule.level,
        settings.backoff,
        rho,
        x_ref,
        rule.exact_hessian,
        K,
    )


def _guess(traj: Trajectory, problem, rule, N: int, fig: TubeFigures, V: np.ndarray):
    """The robust NLP's start on the 2N+1 points: x, u of traj; the Riccati matrix integrated
    backwards along it (scaled by D = sqrt of its largest diagonal); S_d = X v_d (discrete)."""
    T = problem.T
    t = np.linspace(0.0, T, 2 * N + 1)
    x, u = traj.state(t), traj.input(t)
    H = _hold(problem, rule).P_c * rule.terminal_scale
    q, r = np.asarray(rule.q_track, float), rule.r_track
    ones = np.ones(NX)
    Pt = riccati_guess(traj, problem.params, t, H, ones, q, r, problem.f)
    iu = np.triu_indices(NX)
    diag = np.abs(Pt[:, [k for k, (i, j) in enumerate(zip(*iu, strict=False)) if i == j]]).max(
        axis=0
    )
    D = np.sqrt(np.maximum(diag, 1e-6))
    Pt = Pt / (D[iu[0]] * D[iu[1]])
    return np.column_stack([x, Pt, _guess_S(fig, V, T, N)]), u, D


def _guess_S(fig: TubeFigures, V: np.ndarray, T: float, N: int) -> np.ndarray:
    t = np.linspace(0.0, T, 2 * N + 1)
    M = fig.X.shape[0] - 1
    grid = np.minimum(np.arange(M + 1) * SAMPLE_PERIOD, T)
    XV = np.einsum("kip,pd->kdi", fig.X, V).reshape(M + 1, -1)
    return np.column_stack([np.interp(t, grid, XV[:, j]) for j in range(XV.shape[1])])


def _energy(best, start) -> float:
    return start.energy if best is None else best[1].energy


def _trajectory(sol: RobustSolution, problem: TransitionProblem) -> Trajectory:
    return Trajectory.from_knots(
        "hermite-simpson",
        sol.t[::2],
        sol.x[::2],
        sol.u[::2],
        problem.params,
        u_mid=sol.u[1::2],
    )


def _attempt(stage: str, sol: RobustSolution, verified, note: str) -> Attempt:
    return Attempt(
        stage,
        "robust",
        "hermite-simpson",
        sol.n_segments,
        sol.status,
        sol.cost,
        sol.energy,
        sol.iterations,
        sol.solve_time,
        (),
        verified,
        note,
    )


def _frozen_points(traj, fig, V, T, N):
    """x, S = X v_d and the frozen discrete gains (at the interval midpoints) on the points."""
    t = np.linspace(0.0, T, 2 * N + 1)
    mid = (np.arange(fig.K.shape[0]) + 0.5) * SAMPLE_PERIOD
    K = np.column_stack([np.interp(t, mid, fig.K[:, i]) for i in range(NX)])
    return np.column_stack([traj.state(t), _guess_S(fig, V, T, N)]), traj.input(t), K


def _frozen_rounds(problem, start, before, rule, settings, N, attempts, progress):
    """Frozen-gain rounds with a trust region: each solve keeps K of the current trajectory
    and a proximity weight `trust` to it; the step is accepted only when the measured robust
    cost (energy + penalty with the gains re-designed on the new trajectory) falls; the trust
    weight is halved after an accepted step and quadrupled after a rejected one."""
    traj, fig, energy = start.trajectory, before, start.energy
    best, trust = None, rule.trust
    for r in range(rule.rounds):
        V = parameter_directions(fig.X, rule)
        guess, u, K = _frozen_points(traj, fig, V, problem.T, N)
        setup = _setup(problem, rule, settings, V, np.ones(NX), trust, guess[:, :NX], K)
        sol = solve_robust_nlp(problem, N, guess, u, setup, rule.max_iter)
        if not sol.success:
            attempts.append(_attempt("robust", sol, False, f"round {r + 1}: solver failed"))
            progress(f"{problem.label}: robust round {r + 1} N={N}: {sol.status}")
            trust *= 4
            continue
        new = _trajectory(sol, problem)
        new_fig = measure_tube(new, problem, rule)
        ok = new_fig.penalty + sol.energy < fig.penalty + energy
        attempts.append(
            _attempt(
                "robust",
                sol,
                None,
                f"round {r + 1} ({'accepted' if ok else 'rejected'}, "
                f"trust {trust:g}): measured {new_fig.as_dict()}",
            )
        )
        progress(
            f"{problem.label}: robust round {r + 1} N={N} trust {trust:g}: J = {sol.energy:.2f}, "
            f"penalty {sol.penalty:.1f} (NLP) / {new_fig.penalty:.1f} (measured), max "
            f"sigma_theta {new_fig.max_sigma_theta:.3f} rad, {'accepted' if ok else 'rejected'} "
            f"({sol.iterations} it, {sol.solve_time:.1f} s)"
        )
        if ok:
            traj, fig, energy, best = new, new_fig, sol.energy, (new_fig, sol, new)
            trust /= 2
        else:
            trust *= 4
    return best


def _riccati_rounds(problem, start, before, rule, settings, N, attempts, progress):
    """Rounds with the gains inside the NLP (the DRE as states): only the directions are
    refreshed between rounds."""
    traj, fig = start.trajectory, before
    best = None  # (figures, solution, trajectory)
    for r in range(rule.rounds):
        V = parameter_directions(fig.X, rule)
        if best is None:
            guess, u, D = _guess(traj, problem, rule, N, fig, V)
        else:  # warm: the last solution's x, P; its sensitivities projected on the new V
            guess, u = best[1].xa.copy(), best[1].u
            guess[:, NX + NPT :] = _guess_S(fig, V, problem.T, N)
        sol = solve_robust_nlp(
            problem, N, guess, u, _setup(problem, rule, settings, V, D), rule.max_iter
        )
        if not sol.success:
            attempts.append(_attempt("robust", sol, False, f"round {r + 1}: solver failed"))
            progress(f"{problem.label}: robust round {r + 1} N={N}: {sol.status}")
            break
        new = _trajectory(sol, problem)
        new_fig = measure_tube(new, problem, rule)
        attempts.append(
            _attempt("robust", sol, None, f"round {r + 1}: measured {new_fig.as_dict()}")
        )
        progress(
            f"{problem.label}: robust round {r + 1} N={N}: J = {sol.energy:.2f}, penalty "
            f"{sol.penalty:.1f} (NLP) / {new_fig.penalty:.1f} (measured), max sigma_theta "
            f"{new_fig.max_sigma_theta:.3f} rad ({sol.iterations} it, {sol.solve_time:.1f} s)"
        )
        gain = 1.0 - (new_fig.penalty + sol.energy) / (fig.penalty + _energy(best, start))
        if best is None or new_fig.penalty + sol.energy < best[0].penalty + best[1].energy:
            best = (new_fig, sol, new)
        traj, fig = new, new_fig
        if gain < rule.min_gain:
            break
    return best
