"""The feedforward pipeline: explore, refine, verify, keep the best verified solution.

For one transition:
 1. Explore on a coarse mesh (N = `n_coarse`) with every transcription in `explore`, from the
    paper's straight-line guess and `starts` seeded smooth guesses. If the straight line fails,
    rescue it by continuation: first in the limits (solve with widened limits, then warm-start
    the true ones), then in T (a longer T, then the true one).
 2. Refine the best distinct coarse candidates with the final transcription (Hermite-Simpson by
    default): warm start on a finer uniform mesh, verify, and grow N from the measured error
    (HS error falls as N^-4) until every check of `rdip.feedforward.verify` passes, up to `n_max`.
 3. Keep the lowest-cost verified solution and say which one and why.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.hardware import SAMPLE_RATE
from rdip.feedforward.guesses import resampled, seeded, straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import CollocationSolution, get_transcription
from rdip.feedforward.verify import Tolerances, Verification, verify


class SolveError(RdipError):
    """No verified solution: the message names the transition, the active limits, what to try."""


@dataclass(frozen=True)
class SolverSettings:
    """Choices of the pipeline. All defaults are what `rdip solve` uses."""

    explore: tuple[str, ...] = ("trapezoidal", "hermite-simpson")
    final: str = "hermite-simpson"
    n_coarse: int = 50
    mesh_ladder: tuple[int, ...] = (80, 100, 120, 150, 180, 220, 270, 330, 400, 500, 640, 800)
    starts: int = 5
    refine_top: int = 3
    seed: int = 0
    sample_rate: float = SAMPLE_RATE
    tol: Tolerances = field(default_factory=Tolerances)
    max_iter: int = 1000
    refine_max_iter: int = 150
    max_mesh_growth: float = 2.5
    backoff: float = 5e-4

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["tol"] = dict(self.tol.__dict__)
        d["explore"] = list(self.explore)
        d["mesh_ladder"] = list(self.mesh_ladder)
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


def solve_transition(
    problem: TransitionProblem,
    settings: SolverSettings | None = None,
    progress: ProgressFn = _quiet,
    guesses: tuple[tuple[str, Trajectory], ...] = (),
) -> FeedforwardResult:
    """Run the pipeline for one transition. `guesses`: extra (label, trajectory) starting
    points, e.g. a neighbouring or time-reversed solution (time is stretched to this T).
    Raises SolveError when nothing verifies."""
    settings = settings or SolverSettings()
    if problem.free_time and settings.backoff < 2e-3:
        # Minimum-time inputs are bang-bang: the quadratic u overshoots more at the switches.
        settings = dataclasses.replace(settings, backoff=2e-3)
    t_start = time.perf_counter()
    attempts: list[Attempt] = []
    candidates = _explore(problem, settings, attempts, progress, guesses)
    if not candidates:
        raise SolveError(_failure_message(problem, attempts, "no coarse solve converged"))
    # Polish: every distinct motion is re-solved with the final transcription on the coarse
    # mesh (cheap), which gives comparable costs and the error estimate for the fine mesh.
    polished = []
    for sol, origin in _distinct(candidates, settings.refine_top, problem):
        if sol.transcription != settings.final:
            sol = _polish(problem, sol, origin, settings, attempts)
        if sol is not None:
            polished.append((sol, origin))
    polished = _distinct(polished, settings.refine_top, problem)
    first = []
    best = None
    for sol, origin in polished:  # cheapest first; the next takes over if one fails
        coarse = Trajectory.from_solution(sol, problem.params)
        n_first = min(
            _first_fine_mesh(problem, [(sol, origin)], settings),
            _next_rung(settings, settings.max_mesh_growth * sol.n_segments),
        )
        step = _refine_step(problem, coarse, n_first, origin, settings, attempts, progress)
        if step is None:
            continue
        first.append(step)
        best = _refine(problem, step, settings, attempts, progress)
        if best is not None:
            break
    if best is None:
        raise SolveError(
            _failure_message(problem, attempts, "no refined solution passed verification")
        )
    others = ", ".join(
        f"{o}: J = {c.energy:.2f} on N = {c.n_segments}" for c, o in polished if o != best[4]
    )
    why = (
        f"kept {best[4]} refined to {best[0].transcription} N = {best[0].n_segments}: "
        f"lowest-cost verified solution, J = {best[0].energy:.2f}"
    )
    if others:
        why += f" (other motions on the coarse mesh: {others})"
    progress(f"{problem.label}: {why}")
    return FeedforwardResult(
        problem,
        best[1],
        best[2],
        best[0],
        best[3],
        tuple(attempts),
        why,
        time.perf_counter() - t_start,
    )


def _record(attempts, stage, guess, sol, verified=None, note=""):
    attempts.append(
        Attempt(
            stage,
            guess,
            sol.transcription,
            sol.n_segments,
            sol.status,
            sol.energy,
            sol.iterations,
            sol.solve_time,
            sol.active,
            verified,
            note,
        )
    )


def _explore(problem, settings, attempts, progress, guesses=()):
    """Coarse solves from every start; returns the converged (solution, origin) pairs."""
    rng = np.random.default_rng([settings.seed, problem.transition.number])
    N = settings.n_coarse
    found = []
    final = get_transcription(settings.final)
    for label, traj in guesses:
        guess, T_guess = _start_from(problem, traj, final, N)
        sol = final.solve(problem, N, guess, T_guess, settings.max_iter, settings.backoff)
        _record(attempts, "explore", label, sol)
        progress(
            f"{problem.label}: {final.name} N={N} from {label}: {sol.status} J={sol.energy:.2f}"
        )
        if sol.success:
            found.append((sol, label))
    for name in settings.explore:
        tr = get_transcription(name)
        sol = tr.solve(
            problem,
            N,
            straight_line(problem, tr, N),
            max_iter=settings.max_iter,
            backoff=settings.backoff,
        )
        _record(attempts, "explore", "straight line", sol)
        progress(
            f"{problem.label}: {name} N={N} straight line: {sol.status} "
            f"J={sol.energy:.2f} ({sol.iterations} it, {sol.solve_time:.2f} s)"
        )
        if sol.success:
            found.append((sol, f"{name} straight line"))
        else:
            rescued = _continuation(problem, tr, N, settings, attempts, progress)
            if rescued is not None:
                found.append(rescued)
        for i in range(settings.starts if name == settings.explore[0] else 0):
            guess = seeded(problem, tr, N, rng)
            sol = tr.solve(problem, N, guess, max_iter=settings.max_iter, backoff=settings.backoff)
            _record(attempts, "explore", f"seed {i}", sol)
            if sol.success:
                found.append((sol, f"{name} seeded start {i}"))
        progress(
            f"{problem.label}: {name} N={N}: {settings.starts} seeded starts, "
            f"{sum(1 for s, o in found if o.startswith(name))} converged so far"
        )
    return found


def _continuation(problem, tr, N, settings, attempts, progress):
    """Widened limits, then longer T: solve the easier problem, warm-start the true one."""
    for label, easier in (
        ("limit continuation x1.5", problem.with_limits(problem.limits.scaled(1.5))),
        ("T continuation x1.3", problem.with_duration(problem.T * 1.3)),
    ):
        sol = tr.solve(
            easier,
            N,
            straight_line(easier, tr, N),
            max_iter=settings.max_iter,
            backoff=settings.backoff,
        )
        _record(attempts, "rescue", label + " (easier problem)", sol)
        if not sol.success:
            continue
        traj = Trajectory.from_solution(sol, problem.params)
        guess, T_guess = _start_from(problem, traj, tr, N)
        sol = tr.solve(problem, N, guess, T_guess, settings.max_iter, settings.backoff)
        _record(attempts, "rescue", label, sol)
        progress(f"{problem.label}: {tr.name} rescue by {label}: {sol.status}")
        if sol.success:
            return sol, f"{tr.name} straight line rescued by {label}"
    return None


def _distinct(candidates, k, problem, separation: float = 0.2):
    """The k lowest-cost candidates that are different motions: their angle histories differ
    somewhere by more than `separation` [rad] (coarse costs of different transcriptions of the
    same motion differ, so costs alone cannot tell)."""
    s = np.linspace(0.0, 1.0, 101)  # normalised time: free-time candidates differ in T
    chosen, shapes = [], []
    for sol, origin in sorted(candidates, key=lambda c: c[0].cost):
        traj = Trajectory.from_solution(sol, problem.params)
        shape = traj.state(s * traj.T)[:, :3]
        if all(np.max(np.abs(shape - other)) > separation for other in shapes):
            chosen.append((sol, origin))
            shapes.append(shape)
        if len(chosen) == k:
            break
    return chosen


def _first_fine_mesh(problem, candidates, settings) -> int:
    """N for the first refinement, predicted from the coarse Hermite-Simpson error (HS's error
    over a knot interval falls as N^-4); the ladder's first rung when there is no HS candidate."""
    from rdip.feedforward.verify import knot_interval_errors

    estimates = []
    for sol, _ in candidates:
        if sol.transcription == "hermite-simpson":
            traj = Trajectory.from_solution(sol, problem.params)
            err = float(np.max(knot_interval_errors(traj, problem)[:, :3]))
            estimates.append(sol.n_segments * 1.1 * (err / settings.tol.dynamics_tol) ** 0.25)
    return _next_rung(settings, min(estimates) if estimates else settings.mesh_ladder[0])


def _start_from(problem, traj, tr, N):
    """A guess on tr's points from `traj`: stretched to the problem's T, or, for free time,
    at the trajectory's own duration (which then is the T guess)."""
    T = traj.T if problem.free_time else problem.T
    return resampled(traj, tr, N, T), T


def _polish(problem, sol, origin, settings, attempts):
    """Re-solve a coarse candidate with the final transcription on the same coarse mesh."""
    tr = get_transcription(settings.final)
    traj = Trajectory.from_solution(sol, problem.params)
    guess, T_guess = _start_from(problem, traj, tr, settings.n_coarse)
    out = tr.solve(problem, settings.n_coarse, guess, T_guess, settings.max_iter, settings.backoff)
    _record(attempts, "polish", origin, out)
    return out if out.success else None


def _refine_step(problem, guess_traj, N, origin, settings, attempts, progress):
    """One Hermite-Simpson (or `settings.final`) solve on N segments, verified."""
    tr = get_transcription(settings.final)
    guess, T_guess = _start_from(problem, guess_traj, tr, N)
    sol = tr.solve(
        problem, N, guess, T_guess, settings.refine_max_iter, settings.backoff, warm=True
    )
    if not sol.success:  # the warm start stalled: start the barrier afresh from the same guess
        _record(attempts, "refine", origin, sol, False, "warm start stalled; retrying cold")
        sol = tr.solve(problem, N, guess, T_guess, 2 * settings.refine_max_iter, settings.backoff)
    if not sol.success:
        _record(attempts, "refine", origin, sol, False, "solver failed")
        progress(f"{problem.label}: refine {origin} N={N}: {sol.status}")
        return None
    traj = Trajectory.from_solution(sol, problem.params)
    sampled = traj.sample(settings.sample_rate, problem.params)
    ver = verify(traj, problem, settings.tol, sampled)
    _record(attempts, "refine", origin, sol, ver.passed, "; ".join(ver.reasons))
    progress(
        f"{problem.label}: refine {origin} -> {tr.name} N={N}: J={sol.energy:.2f}, "
        f"dynamics error {ver.dynamics_error_angles:.1e} rad, window "
        f"{_fmt(ver.window_error)} rad: "
        f"{'verified' if ver.passed else 'not yet (' + '; '.join(ver.reasons) + ')'}"
    )
    return sol, traj, sampled, ver, origin


def _refine(problem, step, settings, attempts, progress):
    """Grow N along the mesh ladder until the step verifies; None if it cannot."""
    tol = settings.tol
    while True:
        sol, traj, _, ver, origin = step
        if ver.passed:
            return step
        accuracy_only = all(
            r.startswith(("dynamics error", "sampled file", "limit on")) for r in ver.reasons
        )
        N = sol.n_segments
        if not accuracy_only or N >= settings.mesh_ladder[-1]:
            return None
        ratio = max(
            ver.dynamics_error_angles / tol.dynamics_tol,
            (ver.window_error or 0.0) / tol.window_tol,
            1.0,
        )
        wanted = min(N * 1.1 * ratio**0.25, N * settings.max_mesh_growth)
        step = _refine_step(
            problem,
            traj,
            _next_rung(settings, wanted, above=N),
            origin,
            settings,
            attempts,
            progress,
        )
        if step is None:
            return None


def _fmt(v: float | None) -> str:
    return "not checked" if v is None else f"{v:.1e}"


def _next_rung(settings, wanted: float, above: int = 0) -> int:
    """The smallest mesh of the ladder >= wanted and > above (the ladder's top at most).
    A fixed ladder lets every transition reuse the same compiled NLPs."""
    for n in settings.mesh_ladder:
        if n >= wanted and n > above:
            return n
    return settings.mesh_ladder[-1]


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
