"""Continuation: carry verified motions of the library to the problem asked.

A motion verified on one rig (duration, limits) is, deformed, still a local optimum on a rig a
few percent off: warm-started from it, IPOPT converges to it in a handful of iterations. For
the library motions offered (`rdip.feedforward.library.Library.seeds`, nearest first):

1. **Distinct**: a motion within SAME_MOTION of a nearer one is dropped.
2. **Screen**: each is continued on the coarse mesh SCREEN_N (a warm solve of at most
   SCREEN_MAX_ITER iterations); two that land on one motion count once; cheapest first.
3. **Direct step**: the cheapest is continued with the final transcription on the mesh its
   coarse error predicts (its own mesh when there was nothing to screen), warm-started from the
   motion itself, verified (`rdip.feedforward.refine.refine_step`) and refined along the mesh
   ladder if only the mesh is short (`refine`).
4. **Homotopy** when the direct step does not converge: the problem is blended from the one the
   motion solved (s = 0) to the one asked (s = 1), every parameter, T and limit linearly in s,
   with an adaptive step (double after a converged step, halve after a failed one, give up
   below 1/16); each step warm-starts the next; the last is the direct step above.

After the first verified motion, a rival is continued only when its coarse cost is within
SCREEN_MARGIN of the cheapest (minimum time: never); with a candidate rule, every motion within
the rule's energy cap, and the rule picks (`rdip.feedforward.pipeline.keep_best`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from rdip.core.params import Params
from rdip.feedforward.catalogue import Limits
from rdip.feedforward.explore import start_from
from rdip.feedforward.library import seed_trajectory
from rdip.feedforward.pipeline import FeedforwardResult, converge_time, keep_best
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.records import Attempt
from rdip.feedforward.refine import next_rung, refine, refine_step
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import get_transcription
from rdip.feedforward.verify import knot_interval_errors

WARM = "continue"  # the IPOPT start of a continuation step (rdip.feedforward.nlp)
MIN_STEP = 1.0 / 16  # the smallest homotopy step before a motion is given up
# Two motions are one when no angle differs by more than this [rad] at any fraction of T; a
# design's motion inside its margins and the energy-optimal one differ by ~0.01-0.05 rad.
SAME_MOTION = 0.1
# Continued motions whose costs agree to this (relative) are the same local optimum reached
# from two seeds: the nearer seed's is kept, so the result does not hang on the last digits.
EQUAL_COST = 1e-6
# Screening: every distinct seed is first continued on the coarse mesh SCREEN_N, at most
# SCREEN_MAX_ITER iterations; after the first verified motion, another is refined only when its
# coarse cost is within SCREEN_MARGIN of the cheapest coarse cost. Measured on the 10 %-off rig
# (docs/notes/2026-12-24-motion-library.md): the coarse order was the refined order on every
# transition; capped at 40 iterations every best motion was kept (25 lost transition 7's); N = 50
# kept the same energies as N = 100 with 13.5 s of solving for the batch against 16.8 s.
SCREEN_N = 50
SCREEN_MAX_ITER = 40
SCREEN_MARGIN = 0.05


def _blend(a: float, b: float, s: float) -> float:
    return a + s * (b - a)


def _blend_limits(seed: dict, target: Limits, s: float) -> Limits:
    def opt(name):
        mine, theirs = seed.get(name), getattr(target, name)
        if mine is None or theirs is None:
            return theirs
        if isinstance(theirs, tuple):
            return tuple(_blend(m, t, s) for m, t in zip(mine, theirs, strict=True))
        return _blend(mine, theirs, s)

    return Limits(
        _blend(seed["theta_max"], target.theta_max, s),
        _blend(seed["theta_dot_max"], target.theta_dot_max, s),
        _blend(seed["u_max"], target.u_max, s),
        opt("alpha_bounds"),
        opt("beta_bounds"),
        opt("alpha_dot_max"),
        opt("beta_dot_max"),
    )


def blended(problem: TransitionProblem, record: dict, s: float) -> TransitionProblem:
    """The problem at homotopy parameter s: s = 0 the one the motion (index `record`) solved,
    s = 1 `problem` (boundary states and objective are the same by construction)."""
    seed_p = record["params"]
    target = problem.params.as_dict()
    params = Params.from_mapping(
        {n: _blend(float(seed_p.get(n, v)), v, s) for n, v in target.items()}, source="homotopy"
    )
    out = dataclasses.replace(problem, params=params, limits_override=None)
    out = out.with_limits(_blend_limits(record["limits"], problem.limits, s))
    if not problem.free_time:
        out = out.with_duration(_blend(record["T"], problem.T, s))
    return out


def _homotopy(problem, record, start, N, origin, settings, attempts, progress):
    """Walk s from 0 to 1; the verified step at s = 1 (or None)."""
    tr = get_transcription(settings.final)
    s, ds, guess = 0.0, 0.5, start
    expand = None if problem.free_time else False
    while True:
        s_try = min(1.0, s + ds)
        if s_try >= 1.0:
            return refine_step(problem, guess, N, origin, settings, attempts, progress, WARM)
        sub = blended(problem, record, s_try)
        g, T_guess = start_from(sub, guess, tr, N)
        sol = tr.solve(
            sub, N, g, T_guess, settings.refine_max_iter, settings.backoff, warm=WARM, expand=expand
        )
        attempts.append(
            Attempt.of("continue", origin, sol, False, f"homotopy step s = {s_try:.4g}")
        )
        if sol.success:
            guess, s = Trajectory.from_solution(sol, sub.params), s_try
            ds = min(2 * ds, 1.0 - s)
            progress(f"{problem.label}: {origin}: homotopy at s = {s:.3g}")
        else:
            ds /= 2
            if ds < MIN_STEP:
                progress(f"{problem.label}: {origin}: homotopy stalled at s = {s:.3g}")
                return None


def continue_motion(problem, record, start, origin, settings, attempts, progress, N=None):
    """One motion (its index `record`, its knot Trajectory `start`) continued to `problem` on N
    segments (default: the motion's own mesh): the verified RefineStep, or None."""
    N = int(record["n_segments"]) if N is None else N
    step = refine_step(problem, start, N, origin, settings, attempts, progress, WARM)
    if step is None:
        step = _homotopy(problem, record, start, N, origin, settings, attempts, progress)
    if step is None:
        return None
    return refine(problem, step, settings, attempts, progress)


def motion_shape(knots) -> np.ndarray:
    """The angles (theta, alpha, beta) at 41 equally spaced fractions of T, shape (41, 3)."""
    return knots.state(np.linspace(0.0, knots.T, 41))[:, :3]


def _distinct(seeds, progress) -> list:
    """The seeds (nearest first) that load and pass their checks, without those that are the
    same motion as a nearer one (every angle within SAME_MOTION of it at every fraction of T:
    e.g. one design's motion inside its margins and the energy-optimal one): [(motion,
    distance, stored)]."""
    out, shapes = [], []
    for motion, dist in seeds:
        stored = seed_trajectory(motion, progress)
        if stored is None:
            continue
        shape = motion_shape(stored.knots)
        if any(float(np.max(np.abs(shape - s))) < SAME_MOTION for s in shapes):
            continue
        shapes.append(shape)
        out.append((motion, dist, stored))
    return out


def _fine_mesh(problem, screen, settings) -> int | None:
    """The mesh the motion is continued on: predicted from the error of its coarse
    continuation `screen` (Hermite-Simpson's error falls as N^-4), as the full search's first
    refinement rung is; None (the motion's own mesh) when it was not screened."""
    # Measured on the 10 %-off rig: 17.0 s of solving for the batch against 20.0 s on the
    # motions' own meshes, the same energies (docs/notes/2026-12-24-motion-library.md).
    if screen is None:
        return None
    err = float(np.max(knot_interval_errors(screen, problem)[:, :3]))
    wanted = SCREEN_N * 1.1 * (err / settings.tol.dynamics_tol) ** 0.25
    return next_rung(settings, wanted)


def _screened(problem, offered, settings, attempts, choose) -> list:
    """The distinct seeds with their cost continued on the coarse mesh SCREEN_N (one warm solve
    each, ~0.05-0.2 s): [(motion, distance, seed, coarse cost, coarse Trajectory or None)],
    cheapest first; a seed whose
    coarse solve fails comes last (inf) and is continued on its own mesh only if none before it
    verifies. One seed: not screened. With a candidate rule the margin is the rule's energy cap
    (`max_price`), since the rule weighs every motion within it."""
    if len(offered) < 2 or problem.free_time:
        return [(m, d, st, 0.0, None) for m, d, st in offered]
    tr = get_transcription(settings.final)
    rows = []
    for motion, dist, stored in offered:
        g, T_guess = start_from(problem, stored.knots, tr, SCREEN_N)
        sol = tr.solve(
            problem, SCREEN_N, g, T_guess, SCREEN_MAX_ITER, settings.backoff,
            warm=WARM, expand=False,
        )  # fmt: skip
        attempts.append(Attempt.of("screen", motion.key, sol, None, "coarse continuation"))
        coarse = Trajectory.from_solution(sol, problem.params) if sol.success else None
        shape = motion_shape(coarse) if coarse is not None else None
        rows.append((motion, dist, stored, sol.cost if sol.success else np.inf, coarse, shape))
    kept, shapes = [], []
    for *row, shape in rows:  # two seeds that land on one motion: the nearer one (the first)
        if shape is not None:
            if any(float(np.max(np.abs(shape - s))) < SAME_MOTION for s in shapes):
                continue
            shapes.append(shape)
        kept.append(tuple(row))
    rows = sorted(kept, key=lambda r: r[3])
    if choose is not None:  # the rule compares them all: keep those within its energy cap
        cap = getattr(choose, "max_price", None)
        if cap is not None and np.isfinite(rows[0][3]):
            rows = [r for r in rows if r[3] <= (1 + cap) * rows[0][3] or not np.isfinite(r[3])]
    return rows


def continue_from_library(problem, seeds, settings, progress, choose=None):
    """Continue every motion of `seeds` ((Motion, distance), nearest first) that may win to
    `problem`; a FeedforwardResult (kept as the full search keeps) or None when none verifies.
    Its `kept` names the motion and the path."""
    t0 = time.perf_counter()
    attempts: list[Attempt] = []
    verified, tried = [], []
    offered = _screened(problem, _distinct(seeds, progress), settings, attempts, choose)
    for motion, dist, stored, coarse, screen in offered:
        if verified and choose is None and problem.free_time:
            continue
        if verified and coarse > (1 + SCREEN_MARGIN) * offered[0][3]:
            continue  # cannot win (its coarse cost is beyond the margin): not refined
        origin = f"{motion.label()}, {100 * dist:.1f} % away"
        tried.append(origin)
        N = _fine_mesh(problem, screen, settings)
        step = continue_motion(
            problem, motion.record, stored.knots, origin, settings, attempts, progress, N
        )
        if step is not None and problem.free_time:
            step = converge_time(problem, step, settings, attempts, progress)
        if step is not None:
            verified.append((step, motion))
    if not verified:
        return None, tried
    steps = [v for v, _ in verified]
    if choose is None:  # of motions equal in cost to rounding, the first continued
        least = min(v.solution.cost for v in steps)
        steps = [v for v in steps if v.solution.cost <= least * (1 + EQUAL_COST)][:1]
    best, rule_text = keep_best(problem, steps, choose)
    motion = next(m for v, m in verified if v is best)
    sol = best.solution
    why = (
        f"continued {best.origin} to {sol.transcription} N = {sol.n_segments}: {rule_text} "
        f"({len(verified)} of {len(tried)} library motion(s) continued)"
    )
    progress(f"{problem.label}: {why}")
    return (FeedforwardResult.of(problem, best, attempts, why, t0), motion), tried
