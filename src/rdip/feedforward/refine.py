"""Stage 2 of the pipeline: refine a coarse motion on finer meshes until it verifies.

The final transcription (Hermite-Simpson by default) is warm-started on a finer uniform mesh
and verified independently (`rdip.feedforward.verify`). While the only failures are ones a
finer mesh cures, N grows from the measured error (Hermite-Simpson's error over a knot interval
falls as N^-4), along a fixed ladder so that every transition reuses the same compiled NLPs.
"""

from __future__ import annotations

import numpy as np

from rdip.feedforward.explore import start_from
from rdip.feedforward.records import Attempt, Candidate, RefineStep
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import get_transcription
from rdip.feedforward.verify import knot_interval_errors, verify


def next_rung(settings, wanted: float, above: int = 0) -> int:
    """The smallest mesh of the ladder >= wanted and > above (the ladder's top at most)."""
    for n in settings.mesh_ladder:
        if n >= wanted and n > above:
            return n
    return settings.mesh_ladder[-1]


def first_fine_mesh(problem, candidate: Candidate, settings) -> int:
    """N for the first refinement, predicted from the coarse Hermite-Simpson error; the
    ladder's first rung when the candidate is no Hermite-Simpson solution. At most
    `max_mesh_growth` times the coarse mesh."""
    sol = candidate.solution
    wanted = settings.mesh_ladder[0]
    if sol.transcription == "hermite-simpson":
        traj = Trajectory.from_solution(sol, problem.params)
        err = float(np.max(knot_interval_errors(traj, problem)[:, :3]))
        wanted = sol.n_segments * 1.1 * (err / settings.tol.dynamics_tol) ** 0.25
    return min(
        next_rung(settings, wanted),
        next_rung(settings, settings.max_mesh_growth * sol.n_segments),
    )


def refine_step(
    problem, guess_traj, N, origin, settings, attempts, progress, warm: bool | str = True
) -> RefineStep | None:
    """One solve of the final transcription on N segments from `guess_traj`, verified.
    `warm`: the IPOPT start (rdip.feedforward.nlp.CollocationNLP.solver)."""
    tr = get_transcription(settings.final)
    guess, T_guess = start_from(problem, guess_traj, tr, N)
    # Fixed T: the mapped NLP on every rung (built in ~0.05 s; the expanded one of N = 80, 100
    # took 0.5-0.7 s for 4-13 warm iterations). Minimum time keeps the default it was measured with.
    expand = None if problem.free_time else False
    sol = tr.solve(
        problem,
        N,
        guess,
        T_guess,
        settings.refine_max_iter,
        settings.backoff,
        warm=warm,
        expand=expand,
    )
    if not sol.success:  # the warm start stalled: start the barrier afresh from the same guess
        attempts.append(
            Attempt.of("refine", origin, sol, False, "warm start stalled; retrying cold")
        )
        sol = tr.solve(
            problem,
            N,
            guess,
            T_guess,
            2 * settings.refine_max_iter,
            settings.backoff,
            expand=expand,
        )
    if not sol.success:
        attempts.append(Attempt.of("refine", origin, sol, False, "solver failed"))
        progress(f"{problem.label}: refine {origin} N={N}: {sol.status}")
        return None
    traj = Trajectory.from_solution(sol, problem.params)
    sampled = traj.sample(settings.sample_rate, problem.params)
    ver = verify(traj, problem, settings.tol, sampled)
    attempts.append(Attempt.of("refine", origin, sol, ver.passed, "; ".join(ver.reasons)))
    progress(
        f"{problem.label}: refine {origin} -> {tr.name} N={N}: J={sol.energy:.2f}, "
        f"dynamics error {ver.dynamics_error_angles:.1e} rad, window "
        f"{_fmt(ver.window_error)} rad: "
        f"{'verified' if ver.passed else 'not yet (' + '; '.join(ver.reasons) + ')'}"
    )
    return RefineStep(sol, traj, sampled, ver, origin)


def refine(problem, step: RefineStep, settings, attempts, progress) -> RefineStep | None:
    """Grow N along the mesh ladder until the step verifies; None if it cannot."""
    tol = settings.tol
    while True:
        ver, N = step.verification, step.solution.n_segments
        if ver.passed:
            return step
        if not ver.mesh_fixable or N >= settings.mesh_ladder[-1]:
            return None
        ratio = max(
            ver.dynamics_error_angles / tol.dynamics_tol,
            (ver.window_error or 0.0) / tol.window_tol,
            1.0,
        )
        wanted = min(N * 1.1 * ratio**0.25, N * settings.max_mesh_growth)
        step = refine_step(
            problem,
            step.trajectory,
            next_rung(settings, wanted, above=N),
            step.origin,
            settings,
            attempts,
            progress,
        )
        if step is None:
            return None


def _fmt(v: float | None) -> str:
    return "not checked" if v is None else f"{v:.1e}"
