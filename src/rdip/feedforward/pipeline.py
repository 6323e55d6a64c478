"""The feedforward pipeline: explore, refine, verify, keep the best verified solution.

For one transition:
 1. Explore on a coarse mesh (N = `n_coarse`) with every transcription in `explore`, from the
    paper's straight-line guess and `starts` seeded smooth guesses. If the straight line fails,
    rescue it by continuation: first in the limits (solve with widened limits, then warm-start
    the true ones), then in T (a longer T, then the true one).
 2. Refine the best distinct coarse candidates with the final transcription (Hermite-Simpson by
    default): warm start on a finer uniform mesh, verify, and grow N from the measured error
    (HS error falls as N^-4) until every check of `rdip.feedforward.verify` passes, up to the
    ladder's top.
    Minimum time: a verified solution is refined further while T still falls (the control
    polygons that bound it between the points are conservative by O(h)).
 3. Keep the lowest-cost verified solution and say which one and why. A motion after the first
    verified one is refined only while it may still win (its coarse cost within `rival_margin`
    of the cheapest refined; minimum time: never), or, with a candidate rule, always.

Stage 1 lives in `rdip.feedforward.explore`, stage 2 in `rdip.feedforward.refine`; the records
they pass are in `rdip.feedforward.records`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rdip.core.errors import RdipError
from rdip.core.hardware import SAMPLE_RATE
from rdip.feedforward.explore import distinct, explore, polish
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.records import Attempt
from rdip.feedforward.refine import first_fine_mesh, next_rung, refine, refine_step
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import CollocationSolution
from rdip.feedforward.verify import Tolerances, Verification

# How much a coarse (N = n_coarse) Hermite-Simpson cost may exceed the refined cost of the
# same motion: measured up to 15 % (transition 9's reversed start: 875.9 coarse, 764.1 refined).
CEILING_MARGIN = 1.25


class SolveError(RdipError):
    """No verified solution: the message names the transition, the active limits, what to try."""


SEARCH_MODES = ("auto", "library", "full")


@dataclass(frozen=True)
class SolverSettings:
    """Choices of the pipeline. All defaults are what `rdip solve` uses."""

    explore: tuple[str, ...] = ("trapezoidal", "hermite-simpson")
    final: str = "hermite-simpson"
    n_coarse: int = 50
    mesh_ladder: tuple[int, ...] = (80, 100, 120, 150, 180, 220, 270, 330, 400, 500, 640, 800)
    starts: int = 5
    min_time_starts: int = 30
    # Minimum time: shooting starts (rdip.feedforward.guesses.shooting), the `keep` best of
    # `min_time_shooting` simulated arm profiles; they found the shortest motions of
    # transitions 3, 4 and 7, which 120 kinematic seeded starts of each did not.
    min_time_shooting: int = 2000
    min_time_shooting_keep: int = 20
    # Minimum time: a verified solution is refined further while T still falls by more than
    # this [s] per step; the control polygons are conservative by O(h), so T converges from
    # above (transition 7: 1.15435 s at N = 150, 1.15389 s at N = 800).
    min_time_converged: float = 1e-5
    refine_top: int = 3
    # Lowest cost: after the first verified motion, another is refined while its coarse cost is
    # within this factor of the cheapest refined (0: only the first, the rule before this one).
    rival_margin: float = CEILING_MARGIN
    seed: int = 0
    sample_rate: float = SAMPLE_RATE
    tol: Tolerances = field(default_factory=Tolerances)
    max_iter: int = 1000
    refine_max_iter: int = 150
    max_mesh_growth: float = 2.5
    backoff: float = 5e-4
    # Minimum time presses the limits on whole arcs, so the back-off costs T (transition 2:
    # 1.17509 s at 5e-4, 1.17484 s at 1e-4); the control polygon bound (transcription `hull`)
    # leaves u no overshoot to absorb.
    min_time_backoff: float = 1e-4

    # Where a transition's solve starts (not part of what is solved, so not of the cache key):
    # "auto" continues the nearest library motions and searches only where none verifies,
    # "library" only continues, "full" only searches (rdip.feedforward.library).
    search: str = "auto"

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d.pop("search")
        d["tol"] = dict(self.tol.__dict__)
        d["explore"] = list(self.explore)
        d["mesh_ladder"] = list(self.mesh_ladder)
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

    @classmethod
    def of(cls, problem, step, attempts, kept: str, t_start: float) -> FeedforwardResult:
        """The result kept from the verified RefineStep `step`; `t_start`: perf_counter at the
        start of its solve."""
        return cls(
            problem,
            step.trajectory,
            step.sampled,
            step.solution,
            step.verification,
            tuple(attempts),
            kept,
            time.perf_counter() - t_start,
        )

    @property
    def cost(self) -> float:
        """The objective of the problem solved: the energy for a fixed duration,
        T + w_E * energy in minimum-time mode."""
        return self.solution.cost

    @property
    def energy(self) -> float:
        """Integral of u^2 dt [rad^2/s^3] of the kept solution."""
        return self.solution.energy


ProgressFn = Callable[[str], None]


def _quiet(_msg: str) -> None:
    pass


def solve_transition(
    problem: TransitionProblem,
    settings: SolverSettings | None = None,
    progress: ProgressFn = _quiet,
    guesses: tuple[tuple[str, Trajectory], ...] = (),
    ceiling: float | None = None,
    choose=None,
) -> FeedforwardResult:
    """Run the pipeline for one transition. `guesses`: extra (label, trajectory) starting
    points, e.g. a neighbouring or time-reversed solution (time is stretched to this T).
    `ceiling`: the objective of a solution already in hand; a coarse motion costing more
    than CEILING_MARGIN times it is not refined (it would not replace that solution).
    `choose`: None keeps the lowest-cost verified solution; a rule with
    `score(transition, trajectory) -> {"measure": float, ...}` (e.g.
    rdip.design.apply.TubeRule) has every distinct motion refined and keeps the verified one
    of smallest measure. Raises SolveError when nothing verifies."""
    settings = settings or SolverSettings()
    if problem.free_time:
        settings = dataclasses.replace(settings, backoff=settings.min_time_backoff)
    t_start = time.perf_counter()
    attempts: list[Attempt] = []
    candidates = explore(problem, settings, attempts, progress, guesses)
    if not candidates:
        raise SolveError(_failure_message(problem, attempts, "no coarse solve converged"))
    # Polish: every distinct motion is re-solved with the final transcription on the coarse
    # mesh (cheap), which gives comparable costs and the error estimate for the fine mesh.
    polished = []
    for c in distinct(candidates, settings.refine_top, problem):
        if c.solution.transcription != settings.final:
            c = polish(problem, c, settings, attempts)
        if c is not None:
            polished.append(c)
    polished = distinct(polished, settings.refine_top, problem)
    if ceiling is not None:
        polished = [c for c in polished if c.solution.cost <= CEILING_MARGIN * ceiling]
        if not polished:
            raise SolveError(
                f"{problem.label}: no coarse motion within {CEILING_MARGIN:g} x the "
                f"objective in hand ({ceiling:.4g}); not refined"
            )
    verified = []
    for c in polished:  # cheapest first; the next takes over if one fails
        if verified and not _rival(problem, c, verified, choose, settings.rival_margin):
            continue
        coarse = Trajectory.from_solution(c.solution, problem.params)
        n_first = first_fine_mesh(problem, c, settings)
        step = refine_step(problem, coarse, n_first, c.origin, settings, attempts, progress)
        if step is None:
            continue
        refined = refine(problem, step, settings, attempts, progress)
        if refined is not None and problem.free_time:
            refined = converge_time(problem, refined, settings, attempts, progress)
        if refined is not None:
            verified.append(refined)
    if not verified:
        raise SolveError(
            _failure_message(problem, attempts, "no refined solution passed verification")
        )
    best, rule_text = keep_best(problem, verified, choose)
    others = ", ".join(
        f"{c.origin}: J = {c.solution.energy:.2f} on N = {c.solution.n_segments}"
        for c in polished
        if c.origin != best.origin
    )
    sol = best.solution
    why = f"kept {best.origin} refined to {sol.transcription} N = {sol.n_segments}: {rule_text}"
    if others:
        why += f" (other motions on the coarse mesh: {others})"
    progress(f"{problem.label}: {why}")
    return FeedforwardResult.of(problem, best, attempts, why, t_start)


def converge_time(problem: TransitionProblem, step, settings, attempts, progress):
    """Minimum time: refine a verified step on rungs >= 1.5 x its mesh while each verifies
    and T falls by more than `settings.min_time_converged` [s]; the last verified step."""
    while step.solution.n_segments < settings.mesh_ladder[-1]:
        N = step.solution.n_segments
        finer = refine_step(
            problem,
            step.trajectory,
            next_rung(settings, 1.5 * N, above=N),
            step.origin,
            settings,
            attempts,
            progress,
        )
        if finer is None or not finer.verification.passed:
            break
        gain = step.solution.T - finer.solution.T
        if gain <= 0:
            break
        step = finer
        progress(f"{problem.label}: T {step.solution.T:.6f} s on N = {step.solution.n_segments}")
        if gain < settings.min_time_converged:
            break
    return step


def _rival(problem: TransitionProblem, c, verified: list, choose, margin: float) -> bool:
    """Whether coarse motion `c` is refined after a verified solution is in hand: always for a
    candidate rule (it compares every motion); for the lowest cost only when its coarse cost
    is within `margin` of the cheapest refined one (coarse and refined costs of one motion
    differ by up to 15 %: the motion cheapest on the coarse mesh need not be the cheapest
    refined), and never in minimum time (each refinement there takes tens of seconds)."""
    if choose is not None:
        return True
    if problem.free_time:
        return False
    return c.solution.cost <= margin * min(v.solution.cost for v in verified)


def keep_best(problem: TransitionProblem, verified: list, choose) -> tuple:
    """The kept refinement step and why: the lowest-cost verified one, or the one of smallest
    `choose.score(...)["measure"]`."""
    if choose is None:
        best = min(verified, key=lambda v: v.solution.cost)  # the first of equal costs
        return best, f"lowest-cost verified solution, J = {best.solution.energy:.2f}"
    cap = getattr(choose, "max_price", None)
    if cap is not None:  # robustness bought at any price is no bargain
        cheapest = min(v.solution.energy for v in verified)
        verified = [v for v in verified if v.solution.energy <= (1 + cap) * cheapest]
    scores = [choose.score(problem.transition, v.trajectory)["measure"] for v in verified]
    i = min(range(len(verified)), key=scores.__getitem__)
    listed = ", ".join(
        f"{v.origin}: J = {v.solution.energy:.2f}, measure {m:.3f}"
        for v, m in zip(verified, scores, strict=True)
    )
    return verified[i], (
        f"smallest {type(choose).__name__} measure {scores[i]:.3f} of {len(verified)} verified "
        f"solution(s) ({listed}), J = {verified[i].solution.energy:.2f}"
    )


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
