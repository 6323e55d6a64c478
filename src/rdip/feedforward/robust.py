"""Robust feedforward ("DIRTREL-lite"): trade energy for a smaller closed-loop tube.

Experimental: no design file uses it yet (docs/design.md#robust-trajectory-optimisation): the
consistent form below (the Riccati equation inside the NLP) takes tens of minutes per
transition on two cores.

The energy-optimal transition is flown with time-varying LQ gains; with the rig's parameters
off, the linearised closed loop strays by dx ~ X e (`rdip.feedback.sensitivity`, the one
measure used here to judge every result). The robust solve, from the verified start:

 1. Measure the current trajectory: its discrete tracking gains with the rule's weights
    (`rdip.feedback.tracking`) and the full sensitivity X (M+1, 7, 19).
 2. Parameter directions: the top `n_dir` right singular vectors of the rows the cost weighs
    (theta at the worst time and along the path, alpha and beta at T).
 3. Solve the robust NLP (`rdip.feedforward.robust_nlp`): Hermite-Simpson on x and the
    sensitivities S_d, cost integral u^2 + w_max max sigma_theta^2 + w_path mean
    sigma_theta^2 + w_pend sum sigma_pend(T)^2, the transition's boundary states and limits.
    Gains: `gains = "frozen"`: K of the current trajectory, with a trust region (proximity
    weight `trust`), a step kept only when the measured robust cost (gains re-designed on
    the new trajectory) falls; `gains = "riccati"`: the DRE inside the NLP, so K is the new
    trajectory's own; rounds then only refresh the directions.
 4. Verify the best round with `rdip.feedforward.verify` (the pipeline's checks); while only
    mesh-fixable checks fail, hold its shape on the next rung of the mesh ladder (energy +
    rho * proximity, the plain transition) and verify again.

Finding (docs: the lead's report): with frozen gains the NLP's predicted tube is not what the
re-designed gains give. On transition 3 a frozen-gain step that the NLP rates at max
sigma_theta 0.49 rad (old gains on the new trajectory) measures 0.91 rad with the gains
re-designed on it, although they differ by only 3 % (median): the new trajectory exploits the
old gains. Only the Riccati form is consistent, and it is ~30x costlier per iteration.

Failure policy: `robust_solve` never returns anything unverified. When no robust round
converges, no robust solution verifies or the measured robust cost does not fall, it returns
`start` with `kept` saying why (a batch keeps a usable trajectory).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from rdip.core.model import NP, NX
from rdip.feedforward.pipeline import FeedforwardResult, ProgressFn, SolverSettings, _quiet
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.records import Attempt
from rdip.feedforward.refine import next_rung
from rdip.feedforward.robust_nlp import RobustSolution, solve_robust_nlp
from rdip.feedforward.robust_rounds import (
    _attempt,
    _frozen_rounds,
    _riccati_rounds,
    _setup,
    _trajectory,
)
from rdip.feedforward.robust_rule import RobustRule, TubeFigures, measure_tube
from rdip.feedforward.transcription import (
    CollocationSolution,
    _active_constraints,
    _variable_bounds,
)
from rdip.feedforward.verify import verify

__all__ = ["RobustRule", "TubeFigures", "measure_tube", "robust_solve"]


def _collocation_solution(sol: RobustSolution, problem: TransitionProblem, backoff: float):
    """The x part as the pipeline's record; cost = the transition's own objective (energy),
    so that trajectory files check as any other (the robust cost is in `kept`)."""
    P = sol.t.size
    points = np.column_stack([sol.x, sol.u])
    lbx, ubx = _variable_bounds(problem, P, backoff)
    return CollocationSolution(
        "hermite-simpson",
        sol.n_segments,
        problem.T,
        sol.t,
        points,
        problem.energy_weight * sol.energy,
        sol.energy,
        sol.status,
        sol.success,
        sol.iterations,
        sol.solve_time,
        sol.constraint_violation,
        _active_constraints(problem, points, problem.T, lbx, ubx),
    )


def robust_solve(
    problem: TransitionProblem,
    start: FeedforwardResult,
    rule: RobustRule,
    settings: SolverSettings,
    progress: ProgressFn = _quiet,
) -> FeedforwardResult:
    """The robust trajectory of `problem` from the verified energy-optimal `start` (module
    docstring). Returns a verified FeedforwardResult: the robust one, or `start` with `kept`
    saying why the robust solve was not kept."""
    t_start = time.perf_counter()
    label = problem.label
    N = rule.n_segments or start.solution.n_segments
    before = measure_tube(start.trajectory, problem, rule)
    progress(f"{label}: robust start J = {start.energy:.2f}, tube {before.as_dict()}")
    attempts: list[Attempt] = []
    rounds = _frozen_rounds if rule.gains == "frozen" else _riccati_rounds
    best = rounds(problem, start, before, rule, settings, N, attempts, progress)
    if best is None:
        return _fallback(
            start, attempts, t_start, "no robust round converged and lowered the measured cost"
        )
    kept = _verified(problem, best, rule, settings, attempts, progress)
    if kept is None:
        return _fallback(start, attempts, t_start, "no robust solution passed verification")
    fig, sol, traj, sampled, ver = kept
    if fig.penalty + sol.energy >= before.penalty + start.energy:
        return _fallback(start, attempts, t_start, "the robust cost did not improve")
    why = (
        f"kept the robust solution (DIRTREL-lite, {rule.n_dir} parameter directions, "
        f"{rule.gains} TVLQR gains), verified on hermite-simpson N = {sol.n_segments}: "
        f"J = {sol.energy:.2f} "
        f"(energy-optimal start {start.energy:.2f}, +{100 * (sol.energy / start.energy - 1):.1f} "
        f"%), max sigma_theta {before.max_sigma_theta:.3f} -> {fig.max_sigma_theta:.3f} rad, "
        f"end sigma_theta {before.end_sigma_theta:.3f} -> {fig.end_sigma_theta:.3f} rad, end "
        f"sigma_alpha/beta {before.end_sigma_alpha:.3f}/{before.end_sigma_beta:.3f} -> "
        f"{fig.end_sigma_alpha:.3f}/{fig.end_sigma_beta:.3f} rad at +-{100 * rule.level:g} %; "
        f"start: {start.kept}"
    )
    progress(f"{label}: {why}")
    return FeedforwardResult(
        problem,
        traj,
        sampled,
        _collocation_solution(sol, problem, settings.backoff),
        ver,
        tuple(start.attempts) + tuple(attempts),
        why,
        start.wall_time + time.perf_counter() - t_start,
    )


def _verified(problem, best, rule, settings, attempts, progress):
    """Verify the best round; while only mesh-fixable checks fail, hold its shape on the next
    rung of the mesh ladder (energy + rho * proximity to it, the plain transition otherwise)
    and verify again. None when it cannot verify."""
    _fig, sol, traj = best
    robust_traj = traj
    while True:
        sampled = traj.sample(settings.sample_rate, problem.params)
        ver = verify(traj, problem, settings.tol, sampled)
        progress(
            f"{problem.label}: robust N={sol.n_segments} verification: "
            f"{'passed' if ver.passed else '; '.join(ver.reasons)}"
        )
        if ver.passed:
            return measure_tube(traj, problem, rule), sol, traj, sampled, ver
        N = sol.n_segments
        if not ver.mesh_fixable or N >= settings.mesh_ladder[-1]:
            return None
        ratio = max(
            ver.dynamics_error_angles / settings.tol.dynamics_tol,
            (ver.window_error or 0.0) / settings.tol.window_tol,
            1.0,
        )
        N = next_rung(settings, min(N * 1.1 * ratio**0.25, N * settings.max_mesh_growth), N)
        t = np.linspace(0.0, problem.T, 2 * N + 1)
        setup = _setup(
            problem,
            rule,
            settings,
            np.zeros((NP, 0)),
            np.ones(NX),
            rule.rho,
            robust_traj.state(t),
        )
        sol = solve_robust_nlp(problem, N, traj.state(t), traj.input(t), setup, rule.max_iter)
        if not sol.success:
            attempts.append(_attempt("robust refine", sol, False, "solver failed"))
            return None
        traj = _trajectory(sol, problem)
        attempts.append(_attempt("robust refine", sol, None, f"proximity rho = {rule.rho:g}"))


def _fallback(start: FeedforwardResult, attempts, t_start: float, why: str) -> FeedforwardResult:
    return dataclasses.replace(
        start,
        attempts=tuple(start.attempts) + tuple(attempts),
        kept=f"robust solve not kept ({why}); {start.kept}",
        wall_time=start.wall_time + time.perf_counter() - t_start,
    )
