"""Solve many transitions: cache, parallel workers, atomic output folder.

Each transition is looked up in the solve cache (`rdip.feedforward.cache`: an entry is used only
when its checksums match and the independent re-check passes; otherwise one warning line and a
new solve). Each solve is stored in the cache as soon as it is solved and verified, not at the
end of the batch: a failure in a later transition or a Ctrl-C keeps the earlier solves. The
reverse pass may then replace an entry with a better solve."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from rdip.core.params import Params
from rdip.feedforward.cache import cache_key, open_cache
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.files import (
    StoredTrajectory,
    build_sidecar,
    csv_name,
    read_trajectory,
    write_trajectory,
)
from rdip.feedforward.pipeline import SolveError, SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory


@dataclass(frozen=True)
class SolveJob:
    """One transition to solve. `guesses`: extra (label, trajectory) starting points; a job
    with guesses is a reverse-pass job (only those starts are tried)."""

    transition: Transition
    params: Params
    settings: SolverSettings
    key: str
    verbose: bool = False
    min_time: bool = False
    guesses: tuple = ()
    choose: object | None = None  # the candidate rule (rdip.feedforward.pipeline.solve_transition)


@dataclass(frozen=True)
class SolveOutcome:
    """A finished job: the sidecar and 1 kHz samples of its solution (None when a reverse-pass
    start led nowhere) and the seconds it took."""

    number: int
    sidecar: dict | None
    sampled: Trajectory | None
    seconds: float = 0.0


@dataclass(frozen=True)
class BatchItem:
    """One transition's outcome. `from_cache`: no solve was needed."""

    stored: StoredTrajectory
    from_cache: bool
    wall_time: float


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _solve_one(job: SolveJob) -> SolveOutcome:
    problem = _problem(job.transition, job.params, job.min_time)
    settings = job.settings
    if job.guesses:  # the reverse pass: only the given starting points
        settings = dataclasses.replace(settings, explore=(), starts=0)
    try:
        result = solve_transition(
            problem,
            settings,
            progress=_log if job.verbose else (lambda _m: None),
            guesses=job.guesses,
            choose=job.choose,
        )
    except SolveError:
        if (
            job.guesses
        ):  # a reverse-pass start that leads nowhere is no error: the first pass stands
            return SolveOutcome(job.transition.number, None, None)
        raise
    sidecar = build_sidecar(result, job.settings.as_dict(), job.key)
    if job.choose is not None:
        sidecar["candidate_measure"] = job.choose.score(job.transition, result.trajectory)
    return SolveOutcome(job.transition.number, sidecar, result.sampled)


def _objective(meta: dict) -> float:
    """What the kept solution minimises: the candidate rule's measure when there is one, else
    the sidecar's cost (J for fixed T, T + w_E J for free T)."""
    if "candidate_measure" in meta:
        return float(meta["candidate_measure"]["measure"])
    return float(meta["cost"])


def _reverse_jobs(todo: list[SolveJob], items, params) -> list[SolveJob]:
    """Jobs re-solving each transition from the time-reversed solution of its reverse
    transition (with little friction the reversal is nearly feasible): local optima found for
    one direction are offered to the other."""
    by_edge = {(j.transition.start.index, j.transition.end.index): j.transition for j in todo}
    jobs = []
    for job in todo:
        tr = job.transition
        partner = by_edge.get((tr.end.index, tr.start.index))
        if partner is None or partner.number not in items:
            continue
        rev = items[partner.number].stored.knots.time_reversed(params)
        label = f"time-reversed solution of transition {partner.number}"
        jobs.append(dataclasses.replace(job, guesses=((label, rev),)))
    return jobs


def _problem(tr: Transition, params: Params, min_time: bool) -> TransitionProblem:
    problem = TransitionProblem(tr, params)
    return problem.minimum_time() if min_time else problem


def solve_transitions(
    transitions: list[Transition],
    params: Params,
    settings: SolverSettings,
    cache_dir: Path | None,
    workers: int = 1,
    verbose: bool = False,
    progress=_log,
    min_time: bool = False,
    choose=None,
) -> list[BatchItem]:
    """Solve (or take from the cache) every transition. `choose`: the candidate rule
    (None: the lowest cost; else an object with `score` and `key()`, part of the cache key). Raises the first SolveError; every
    transition solved before it is in the cache already (stored as each is verified). A cache
    that cannot be used, or an entry that fails its checks, is one warning line on `progress`
    (solving without it). Returns the items in the given order."""
    t0 = time.perf_counter()
    cache = open_cache(cache_dir, progress)
    items: dict[int, BatchItem] = {}
    todo = []
    for tr in transitions:
        extra = {} if choose is None else {"candidate": choose.key()}
        key = cache_key(params, tr, {**settings.as_dict(), "min_time": min_time, **extra})
        hit = cache.lookup(key, _problem(tr, params, min_time), settings) if cache else None
        if hit is not None:
            items[tr.number] = BatchItem(hit, True, 0.0)
            progress(
                f"transition {tr.label}: from cache (key {key}; checksums and re-check "
                f"{1e3 * cache.last_check_s:.0f} ms)"
            )
        else:
            todo.append(SolveJob(tr, params, settings, key, verbose, min_time, choose=choose))
    keys = {job.transition.number: job.key for job in todo}

    def store(scratch: Path, number: int) -> None:
        if cache is not None:
            cache.store(keys[number], scratch, number)

    with tempfile.TemporaryDirectory(prefix="rdip-solve-") as scratch:
        scratch = Path(scratch)
        first = {}
        for out in _run(todo, workers, progress):
            write_trajectory(scratch, out.number, out.sampled, out.sidecar)
            first[out.number] = BatchItem(
                read_trajectory(scratch / csv_name(out.number)), False, out.seconds
            )
            store(scratch, out.number)
        reverse = _reverse_jobs(todo, first, params)
        if reverse:
            progress(
                f"reverse pass: {len(reverse)} transition(s) re-solved from the time-reversed "
                f"solution of their reverse transition"
            )
        for out in _run(reverse, workers, progress, quiet=True):
            number, sidecar, sampled, elapsed = out.number, out.sidecar, out.sampled, out.seconds
            if sidecar is None:
                continue
            old = first[number].stored.meta
            if _objective(sidecar) < _objective(old) * (1 - 1e-4):
                sidecar["kept"] += (
                    f"; reverse pass improved the first pass's "
                    f"{_objective(old):.4g} to {_objective(sidecar):.4g}"
                )
                sidecar["attempts"] = old["attempts"] + sidecar["attempts"]
                sidecar["pipeline_wall_time_s"] += old["pipeline_wall_time_s"]
                write_trajectory(scratch, number, sampled, sidecar)
                progress(
                    f"transition {number}: reverse pass improved {_objective(old):.4g} -> "
                    f"{_objective(sidecar):.4g}"
                )
                first[number] = BatchItem(
                    read_trajectory(scratch / csv_name(number)),
                    False,
                    first[number].wall_time + elapsed,
                )
                store(scratch, number)
        items.update(first)
    progress(
        f"{len(transitions)} transitions ready in {time.perf_counter() - t0:.1f} s "
        f"({sum(1 for i in items.values() if i.from_cache)} from cache)"
    )
    return [items[tr.number] for tr in transitions]


def write_items(directory: Path, items: list[BatchItem]) -> None:
    """Write each item's CSV and sidecar into `directory` (normally a staging folder)."""
    for item in items:
        write_trajectory(directory, item.stored.number, item.stored.sampled, item.stored.meta)


def _run(todo: list[SolveJob], workers: int, progress, quiet: bool = False):
    """Yield a SolveOutcome as each solve finishes."""
    if quiet:
        progress = _quiet_progress
    if not todo:
        return
    if workers <= 1 or len(todo) == 1:
        for job in todo:
            t = time.perf_counter()
            out = _solve_one(job)
            dt = time.perf_counter() - t
            progress(_done_line(out.sidecar, dt))
            yield dataclasses.replace(out, seconds=dt)
        return
    # Most expensive first keeps both cores busy to the end (longer T, more work).
    order = sorted(todo, key=lambda j: -j.transition.T)
    ctx = _mp_context()
    t_start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(_solve_one, j): j for j in order}
        try:
            for fut in as_completed(futures):
                out = fut.result()
                dt = time.perf_counter() - t_start
                side = out.sidecar
                progress(_done_line(side, side["pipeline_wall_time_s"] if side else 0.0))
                yield dataclasses.replace(out, seconds=dt)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _quiet_progress(_msg: str) -> None:
    pass


def _done_line(sidecar: dict | None, seconds: float) -> str:
    if sidecar is None:
        return "a reverse-pass solve found no verified solution"
    v = sidecar["verification"]
    return (
        f"transition {sidecar['transition']['number']:>2}: solved and verified, "
        f"J = {sidecar['energy']:.2f}, {sidecar['transcription']} N = {sidecar['n_segments']}, "
        f"dynamics error {v['dynamics_error_angles_rad']:.1e} rad ({seconds:.1f} s)"
    )


def _mp_context():
    import multiprocessing as mp

    # fork is fastest (no re-import) where available; CasADi holds no threads at this point.
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 4))
