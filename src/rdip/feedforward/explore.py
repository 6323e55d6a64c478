"""Stage 1 of the pipeline: coarse solves from many starts, and the distinct motions found.

Every transcription in `settings.explore` is solved on the coarse mesh from the straight-line
guess and (for the first transcription) `settings.starts` seeded smooth guesses; extra starting
points (a neighbouring or time-reversed solution) go first. A failed straight line is rescued
by continuation: widened limits, then a longer T, each warm-starting the true problem. Minimum
time adds shooting starts (`rdip.feedforward.guesses.shooting`): simulated, not kinematic.
"""

from __future__ import annotations

import numpy as np

from rdip.feedforward.guesses import resampled, seeded, shooting, straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.records import Attempt, Candidate
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import Transcription, get_transcription


def start_from(problem: TransitionProblem, traj: Trajectory, tr: Transcription, N: int):
    """A guess on tr's points from `traj`: stretched to the problem's T, or, for free time,
    at the trajectory's own duration (which then is the T guess)."""
    T = traj.T if problem.free_time else problem.T
    return resampled(traj, tr, N, T), T


def explore(problem, settings, attempts, progress, guesses=()) -> list[Candidate]:
    """Coarse solves from every start; returns the converged candidates."""
    rng = np.random.default_rng([settings.seed, problem.transition.number])
    N = settings.n_coarse
    found: list[Candidate] = []
    final = get_transcription(settings.final)
    for label, traj in guesses:
        guess, T_guess = start_from(problem, traj, final, N)
        sol = final.solve(problem, N, guess, T_guess, settings.max_iter, settings.backoff)
        attempts.append(Attempt.of("explore", label, sol))
        progress(
            f"{problem.label}: {final.name} N={N} from {label}: {sol.status} J={sol.energy:.2f}"
        )
        if sol.success:
            found.append(Candidate(sol, label))
    for name in settings.explore:
        tr = get_transcription(name)
        sol = tr.solve(
            problem,
            N,
            straight_line(problem, tr, N),
            max_iter=settings.max_iter,
            backoff=settings.backoff,
        )
        attempts.append(Attempt.of("explore", "straight line", sol))
        progress(
            f"{problem.label}: {name} N={N} straight line: {sol.status} "
            f"J={sol.energy:.2f} ({sol.iterations} it, {sol.solve_time:.2f} s)"
        )
        if sol.success:
            found.append(Candidate(sol, f"{name} straight line"))
        else:
            rescued = _continuation(problem, tr, N, settings, attempts, progress)
            if rescued is not None:
                found.append(rescued)
        n_seeded = settings.min_time_starts if problem.free_time else settings.starts
        for i in range(n_seeded if name == settings.explore[0] else 0):
            guess, T_guess = _seeded_start(problem, tr, N, rng, i)
            sol = tr.solve(problem, N, guess, T_guess, settings.max_iter, settings.backoff)
            attempts.append(Attempt.of("explore", f"seed {i}", sol))
            if sol.success:
                found.append(Candidate(sol, f"{name} seeded start {i}"))
        progress(
            f"{problem.label}: {name} N={N}: {n_seeded} seeded starts, "
            f"{sum(1 for c in found if c.origin.startswith(name))} converged so far"
        )
        if problem.free_time and name == settings.explore[0]:
            found += _shooting_starts(problem, tr, N, settings, attempts, progress)
    return found


# Minimum time, shooting starts: durations drawn over this fraction of the catalogue's T. The
# shortest motions of transitions 3, 4 and 7 came from simulations of 0.36-0.57 x T.
SHOOTING_T_RANGE = (0.3, 0.75)


def _shooting_starts(problem, tr, N, settings, attempts, progress) -> list[Candidate]:
    """Coarse minimum-time solves from the `min_time_shooting_keep` best of
    `min_time_shooting` simulated random arm profiles (their own stream of the seed, so the
    seeded starts stay as they were)."""
    rng = np.random.default_rng([settings.seed, problem.transition.number, 1])
    T_range = (SHOOTING_T_RANGE[0] * problem.T, SHOOTING_T_RANGE[1] * problem.T)
    starts = shooting(
        problem, rng, settings.min_time_shooting, T_range, settings.min_time_shooting_keep
    )
    found = []
    for i, traj in enumerate(starts):
        guess, T_guess = start_from(problem, traj, tr, N)
        sol = tr.solve(problem, N, guess, T_guess, settings.max_iter, settings.backoff)
        attempts.append(Attempt.of("explore", f"shooting {i}", sol))
        if sol.success:
            found.append(Candidate(sol, f"{tr.name} shooting start {i}"))
    progress(
        f"{problem.label}: {tr.name} N={N}: {len(starts)} shooting starts (best of "
        f"{settings.min_time_shooting} simulated), {len(found)} converged"
        + (f", shortest T = {min(c.solution.T for c in found):.4f} s" if found else "")
    )
    return found


# Minimum time: every other seeded tour is drawn over MIN_TIME_T_GUESS x the catalogue's T,
# with 5 or 10 modes: the shortest motions often swing harder and sooner than any tour at the
# catalogue's T, from which alone the solver stopped 3-25 % above the shortest known times.
MIN_TIME_T_GUESS = (0.45, 0.9)
MIN_TIME_MODES = (5, 10)


def _seeded_start(problem, tr, N, rng, i: int):
    """The i-th seeded guess and its T: at the catalogue's T, but for odd i in minimum time."""
    if not problem.free_time or i % 2 == 0:
        return seeded(problem, tr, N, rng), problem.T
    T = problem.T * rng.uniform(*MIN_TIME_T_GUESS)
    modes = MIN_TIME_MODES[(i // 2) % len(MIN_TIME_MODES)]
    return seeded(problem.with_duration(T), tr, N, rng, n_modes=modes), T


def _continuation(problem, tr, N, settings, attempts, progress) -> Candidate | None:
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
        attempts.append(Attempt.of("rescue", label + " (easier problem)", sol))
        if not sol.success:
            continue
        traj = Trajectory.from_solution(sol, problem.params)
        guess, T_guess = start_from(problem, traj, tr, N)
        sol = tr.solve(problem, N, guess, T_guess, settings.max_iter, settings.backoff)
        attempts.append(Attempt.of("rescue", label, sol))
        progress(f"{problem.label}: {tr.name} rescue by {label}: {sol.status}")
        if sol.success:
            return Candidate(sol, f"{tr.name} straight line rescued by {label}")
    return None


def distinct(
    candidates: list[Candidate], k: int, problem: TransitionProblem, separation: float = 0.2
) -> list[Candidate]:
    """The k lowest-cost candidates that are different motions: their angle histories differ
    somewhere by more than `separation` [rad] (coarse costs of different transcriptions of the
    same motion differ, so costs alone cannot tell)."""
    s = np.linspace(0.0, 1.0, 101)  # normalised time: free-time candidates differ in T
    chosen, shapes = [], []
    for c in sorted(candidates, key=lambda c: c.solution.cost):
        traj = Trajectory.from_solution(c.solution, problem.params)
        shape = traj.state(s * traj.T)[:, :3]
        if all(np.max(np.abs(shape - other)) > separation for other in shapes):
            chosen.append(c)
            shapes.append(shape)
        if len(chosen) == k:
            break
    return chosen


def polish(problem, candidate: Candidate, settings, attempts) -> Candidate | None:
    """Re-solve a coarse candidate with the final transcription on the same coarse mesh."""
    tr = get_transcription(settings.final)
    traj = Trajectory.from_solution(candidate.solution, problem.params)
    guess, T_guess = start_from(problem, traj, tr, settings.n_coarse)
    out = tr.solve(problem, settings.n_coarse, guess, T_guess, settings.max_iter, settings.backoff)
    attempts.append(Attempt.of("polish", candidate.origin, out))
    return Candidate(out, candidate.origin) if out.success else None
