"""The feedforward pipeline: explore, refine, verify, keep the best verified solution.

For one transition:
 1. Explore on a coarse mesh (N = `n_coarse`) with every transcription in `explore`, from the
    paper's straight-line guess and `starts` seeded smooth guesses. If the straight line fails,
    rescue it by continuation: first in the limits (solve with widened limits, then warm-start
    the true ones), then in T (a longer T, then the true one).
 2. Refine the best distinct coarse candidates with the final transcription (Hermite-Simpson by
    default): warm start on a finer uniform mesh, verify, and grow N from the measured error
    (HS error falls as N^-4) until every check of `rdip.verify` passes, up to `n_max`.
 3. Keep the lowest-cost verified solution and say which one and why.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rdip.errors import RdipError
from rdip.guesses import resampled, seeded, straight_line
from rdip.ocp import TransitionProblem
from rdip.trajectory import Trajectory
from rdip.transcription import CollocationSolution, get_transcription
from rdip.verify import Tolerances, Verification, verify


class SolveError(RdipError):
    """No verified solution: the message names the transition, the active limits, what to try."""


@dataclass(frozen=True)
class SolverSettings:
    """Choices of the pipeline. All defaults are what `rdip solve` uses."""

    explore: tuple[str, ...] = ("trapezoidal", "hermite-simpson")
    final: str = "hermite-simpson"
    n_coarse: int = 50
    n_fine: int = 160
    n_max: int = 800
    starts: int = 3
    refine_top: int = 2
    seed: int = 0
    sample_rate: float = 1000.0
    tol: Tolerances = field(default_factory=Tolerances)
    max_iter: int = 3000

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["tol"] = dict(self.tol.__dict__)
        d["explore"] = list(self.explore)
        return d


@dataclass(frozen=True)
class Attempt:
    """One NLP solve of the pipeline, for the log and the sidecar."""

    stage: str
    guess: str
    transcription: str
    n_segments: int
    status: str
    cost: float
    iterations: int
    solve_time: float
    active: tuple[str, ...] = ()
    verified: bool | None = None
    note: str = ""

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["active"] = list(self.active)
        return d


@dataclass(frozen=True)
class FeedforwardResult:
    """The kept solution of one transition. `trajectory` on the knots, `sampled` on the uniform
    grid at `settings.sample_rate`; `solution` is the raw NLP result it came from."""

    problem: TransitionProblem
    trajectory: Trajectory
    sampled: Trajectory
    solution: CollocationSolution
    verification: Verification
    attempts: tuple[Attempt, ...]
    kept: str
    wall_time: float

    @property
    def cost(self) -> float:
        return self.solution.energy


ProgressFn = Callable[[str], None]


def _quiet(_msg: str) -> None:
    pass


def solve_transition(problem: TransitionProblem, settings: SolverSettings | None = None,
                     progress: ProgressFn = _quiet) -> FeedforwardResult:
    """Run the pipeline for one transition. Raises SolveError when nothing verifies."""
    settings = settings or SolverSettings()
    t_start = time.perf_counter()
    attempts: list[Attempt] = []
    candidates = _explore(problem, settings, attempts, progress)
    if not candidates:
        raise SolveError(_failure_message(problem, attempts, "no coarse solve converged"))
    kept: list[tuple[CollocationSolution, Trajectory, Trajectory, Verification, str]] = []
    n_start = _first_fine_mesh(problem, candidates, settings)
    for sol, origin in _distinct(candidates, settings.refine_top, problem):
        refined = _refine(problem, sol, origin, settings, attempts, progress, n_start)
        if refined is not None:
            kept.append(refined)
    if not kept:
        raise SolveError(_failure_message(problem, attempts, "no refined solution passed verification"))
    kept.sort(key=lambda r: r[0].energy)
    best = kept[0]
    others = ", ".join(f"{r[4]}: J = {r[0].energy:.2f}" for r in kept[1:])
    why = (f"kept {best[4]} refined to {best[0].transcription} N = {best[0].n_segments}: "
           f"lowest verified cost J = {best[0].energy:.2f}")
    if others:
        why += f" (other verified: {others})"
    rejected = len(candidates) - len(kept)
    if rejected > 0:
        why += f"; {rejected} coarse candidate(s) not refined or not verified"
    progress(f"{problem.label}: {why}")
    return FeedforwardResult(problem, best[1], best[2], best[0], best[3], tuple(attempts), why,
                             time.perf_counter() - t_start)


def _record(attempts, stage, guess, sol, verified=None, note=""):
    attempts.append(Attempt(stage, guess, sol.transcription, sol.n_segments, sol.status,
                            sol.energy, sol.iterations, sol.solve_time, sol.active, verified, note))


def _explore(problem, settings, attempts, progress) -> list[tuple[CollocationSolution, str]]:
    rng = np.random.default_rng([settings.seed, problem.transition.number])
    N = settings.n_coarse
    found = []
    for name in settings.explore:
        tr = get_transcription(name)
        sol = tr.solve(problem, N, straight_line(problem, tr, N), max_iter=settings.max_iter)
        _record(attempts, "explore", "straight line", sol)
        progress(f"{problem.label}: {name} N={N} straight line: {sol.status} "
                 f"J={sol.energy:.2f} ({sol.iterations} it, {sol.solve_time:.2f} s)")
        if sol.success:
            found.append((sol, f"{name} straight line"))
        else:
            rescued = _continuation(problem, tr, N, settings, attempts, progress)
            if rescued is not None:
                found.append(rescued)
        for i in range(settings.starts if name == settings.explore[0] else 0):
            guess = seeded(problem, tr, N, rng)
            sol = tr.solve(problem, N, guess, max_iter=settings.max_iter)
            _record(attempts, "explore", f"seed {i}", sol)
            if sol.success:
                found.append((sol, f"{name} seeded start {i}"))
        progress(f"{problem.label}: {name} N={N}: {settings.starts} seeded starts, "
                 f"{sum(1 for s, o in found if o.startswith(name))} converged so far")
    return found


def _continuation(problem, tr, N, settings, attempts, progress):
    """Widened limits, then longer T: solve the easier problem, warm-start the true one."""
    for label, easier in (
        ("limit continuation x1.5", problem.with_limits(problem.limits.scaled(1.5))),
        ("T continuation x1.3", problem.with_duration(problem.T * 1.3)),
    ):
        sol = tr.solve(easier, N, straight_line(easier, tr, N), max_iter=settings.max_iter)
        _record(attempts, "rescue", label + " (easier problem)", sol)
        if not sol.success:
            continue
        traj = Trajectory.from_solution(sol, problem.params)
        guess = resampled(traj, tr, N, problem.T)
        sol = tr.solve(problem, N, guess, max_iter=settings.max_iter)
        _record(attempts, "rescue", label, sol)
        progress(f"{problem.label}: {tr.name} rescue by {label}: {sol.status}")
        if sol.success:
            return sol, f"{tr.name} straight line rescued by {label}"
    return None


def _distinct(candidates, k, problem, separation: float = 0.2):
    """The k lowest-cost candidates that are different motions: their angle histories differ
    somewhere by more than `separation` [rad] (coarse costs of different transcriptions of the
    same motion differ, so costs alone cannot tell)."""
    tq = np.linspace(0.0, problem.T, 101)
    chosen, shapes = [], []
    for sol, origin in sorted(candidates, key=lambda c: c[0].energy):
        shape = Trajectory.from_solution(sol, problem.params).state(tq)[:, :3]
        if all(np.max(np.abs(shape - other)) > separation for other in shapes):
            chosen.append((sol, origin))
            shapes.append(shape)
        if len(chosen) == k:
            break
    return chosen


def _first_fine_mesh(problem, candidates, settings) -> int:
    """N for the first refinement, predicted from the coarse Hermite-Simpson error (HS's error
    over a knot interval falls as N^-4); `n_fine` when there is no HS candidate."""
    from rdip.verify import knot_interval_errors

    estimates = []
    for sol, _ in candidates:
        if sol.transcription == "hermite-simpson":
            traj = Trajectory.from_solution(sol, problem.params)
            err = float(np.max(knot_interval_errors(traj, problem)[:, :3]))
            estimates.append(sol.n_segments * 1.1 * (err / settings.tol.dynamics_tol) ** 0.25)
    if not estimates:
        return settings.n_fine
    return int(np.clip(np.ceil(min(estimates) / 10) * 10, settings.n_coarse, settings.n_max))


def _refine(problem, coarse, origin, settings, attempts, progress, n_start):
    tr = get_transcription(settings.final)
    tol = settings.tol
    traj = Trajectory.from_solution(coarse, problem.params)
    N = n_start
    while True:
        guess = resampled(traj, tr, N, problem.T)
        sol = tr.solve(problem, N, guess, max_iter=settings.max_iter)
        if not sol.success:
            _record(attempts, "refine", origin, sol, False, "solver failed")
            progress(f"{problem.label}: refine {origin} N={N}: {sol.status}")
            return None
        traj = Trajectory.from_solution(sol, problem.params)
        sampled = traj.sample(settings.sample_rate, problem.params)
        ver = verify(traj, problem, tol, sampled)
        _record(attempts, "refine", origin, sol, ver.passed, "; ".join(ver.reasons))
        progress(f"{problem.label}: refine {origin} -> {tr.name} N={N}: J={sol.energy:.2f}, "
                 f"dynamics error {ver.dynamics_error_angles:.1e} rad, window "
                 f"{ver.window_error:.1e} rad: "
                 f"{'verified' if ver.passed else 'not yet (' + '; '.join(ver.reasons) + ')'}")
        if ver.passed:
            return sol, traj, sampled, ver, origin
        only_accuracy = all(r.startswith(("dynamics error", "sampled file", "limit on"))
                            for r in ver.reasons)
        if not only_accuracy or N >= settings.n_max:
            return None
        ratio = max(ver.dynamics_error_angles / tol.dynamics_tol,
                    (ver.window_error or 0.0) / tol.window_tol, 1.0)
        N = int(min(settings.n_max, np.ceil(N * max(1.25, 1.1 * ratio**0.25) / 10) * 10))


def _failure_message(problem: TransitionProblem, attempts: list[Attempt], what: str) -> str:
    lim = problem.limits
    statuses = sorted({a.status for a in attempts})
    last_active = _active_summary(attempts)
    return (
        f"{problem.label} (T = {problem.T:g} s, limits |theta| <= {lim.theta_max:g} rad, "
        f"|theta_dot| <= {lim.theta_dot_max:g} rad/s, |u| <= {lim.u_max:g} rad/s^2): {what} "
        f"after {len(attempts)} solves (IPOPT: {', '.join(statuses)}); active limits: "
        f"{last_active}. Try a longer T, wider limits in the catalogue, or more --starts."
    )


def _active_summary(attempts: list[Attempt]) -> str:
    """The limits the failed solves pressed against, with how many attempts touched each."""
    counts: dict[str, int] = {}
    for a in attempts:
        for name in a.active:
            key = name.split(" (")[0]
            counts[key] = counts.get(key, 0) + 1
    if not counts:
        return "none at the points (the boundary conditions or dynamics could not be met)"
    return ", ".join(f"{k} (in {v} of {len(attempts)} solves)" for k, v in sorted(counts.items()))
