"""Solve many transitions: cache, parallel workers, atomic output folder."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from rdip.core.params import Params
from rdip.feedforward.cache import cache_key, cache_lookup, cache_store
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


@dataclass(frozen=True)
class BatchItem:
    """One transition's outcome. `from_cache`: no solve was needed."""

    stored: StoredTrajectory
    from_cache: bool
    wall_time: float


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _solve_one(args) -> tuple[int, dict, object]:
    tr, params, settings, key, verbose, min_time, guesses = args
    problem = TransitionProblem(tr, params)
    if min_time:
        problem = problem.minimum_time()
    run_settings = settings
    if guesses:  # the reverse pass: only the given starting points
        run_settings = dataclasses.replace(settings, explore=(), starts=0)
    try:
        result = solve_transition(
            problem, run_settings, progress=_log if verbose else (lambda _m: None), guesses=guesses
        )
    except SolveError:
        if guesses:  # a reverse-pass start that leads nowhere is no error: the first pass stands
            return tr.number, None, None
        raise
    return tr.number, build_sidecar(result, settings.as_dict(), key), result.sampled


def _objective(meta: dict) -> float:
    """What the solve minimised: J for fixed T, T (+ tiny energy term) in minimum-time mode."""
    if meta.get("mode") == "minimum-time":
        return float(meta["transition"]["T"])
    return float(meta["cost"])


def _reverse_jobs(todo, items, params):
    """Jobs re-solving each transition from the time-reversed solution of its reverse
    transition (with little friction the reversal is nearly feasible): local optima found for
    one direction are offered to the other."""
    by_edge = {(a[0].start.index, a[0].end.index): a[0] for a in todo}
    jobs = []
    for args in todo:
        tr = args[0]
        partner = by_edge.get((tr.end.index, tr.start.index))
        if partner is None or partner.number not in items:
            continue
        rev = items[partner.number].stored.knots.time_reversed(params)
        label = f"time-reversed solution of transition {partner.number}"
        jobs.append((*args[:6], ((label, rev),)))
    return jobs


def solve_transitions(
    transitions: list[Transition],
    params: Params,
    settings: SolverSettings,
    cache_dir: Path | None,
    workers: int = 1,
    verbose: bool = False,
    progress=_log,
    min_time: bool = False,
) -> list[BatchItem]:
    """Solve (or take from the cache) every transition. Raises the first SolveError; what was
    solved before it stays in the cache. Returns the items in the given order."""
    t0 = time.perf_counter()
    items: dict[int, BatchItem] = {}
    todo = []
    for tr in transitions:
        key = cache_key(params, tr, {**settings.as_dict(), "min_time": min_time})
        hit = cache_lookup(cache_dir, key, params, tr)
        if hit is not None:
            items[tr.number] = BatchItem(hit, True, 0.0)
            progress(f"transition {tr.label}: from cache (key {key})")
        else:
            todo.append((tr, params, settings, key, verbose, min_time, ()))
    with tempfile.TemporaryDirectory(prefix="rdip-solve-") as scratch:
        scratch = Path(scratch)
        first = {}
        for number, sidecar, sampled, elapsed in _run(todo, workers, progress):
            write_trajectory(scratch, number, sampled, sidecar)
            first[number] = BatchItem(read_trajectory(scratch / csv_name(number)), False, elapsed)
        reverse = _reverse_jobs(todo, first, params)
        if reverse:
            progress(
                f"reverse pass: {len(reverse)} transition(s) re-solved from the time-reversed "
                f"solution of their reverse transition"
            )
        for number, sidecar, sampled, elapsed in _run(reverse, workers, progress, quiet=True):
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
        for number, item in first.items():
            cache_store(cache_dir, item.stored.meta["cache_key"], scratch, number)
            items[number] = item
    progress(
        f"{len(transitions)} transitions ready in {time.perf_counter() - t0:.1f} s "
        f"({sum(1 for i in items.values() if i.from_cache)} from cache)"
    )
    return [items[tr.number] for tr in transitions]


def write_items(directory: Path, items: list[BatchItem]) -> None:
    """Write each item's CSV and sidecar into `directory` (normally a staging folder)."""
    for item in items:
        write_trajectory(directory, item.stored.number, item.stored.sampled, item.stored.meta)


def _run(todo, workers: int, progress, quiet: bool = False):
    """Yield (number, sidecar, sampled, seconds) as solves finish."""
    if quiet:
        progress = _quiet_progress
    if not todo:
        return
    if workers <= 1 or len(todo) == 1:
        for args in todo:
            t = time.perf_counter()
            number, sidecar, sampled = _solve_one(args)
            dt = time.perf_counter() - t
            progress(_done_line(sidecar, dt))
            yield number, sidecar, sampled, dt
        return
    # Most expensive first keeps both cores busy to the end (longer T, more work).
    order = sorted(todo, key=lambda a: -a[0].T)
    ctx = _mp_context()
    t_start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(_solve_one, a): a for a in order}
        from concurrent.futures import as_completed

        try:
            for fut in as_completed(futures):
                number, sidecar, sampled = fut.result()
                dt = time.perf_counter() - t_start
                progress(_done_line(sidecar, sidecar["pipeline_wall_time_s"] if sidecar else 0.0))
                yield number, sidecar, sampled, dt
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
        f"J = {sidecar['cost']:.2f}, {sidecar['transcription']} N = {sidecar['n_segments']}, "
        f"dynamics error {v['dynamics_error_angles_rad']:.1e} rad ({seconds:.1f} s)"
    )


def _mp_context():
    import multiprocessing as mp

    # fork is fastest (no re-import) where available; CasADi holds no threads at this point.
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 4))
