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
from dataclasses import dataclass
from pathlib import Path

from rdip.core.params import Params
from rdip.feedforward.cache import cache_key, open_cache
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.continuation import continue_from_library
from rdip.feedforward.files import (
    StoredTrajectory,
    build_sidecar,
    csv_name,
    read_trajectory,
    write_trajectory,
)
from rdip.feedforward.library import index_record, open_library
from rdip.feedforward.pipeline import SolveError, SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.workers import JobRunner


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
    ceiling: float | None = None
    choose: object | None = None  # the candidate rule (rdip.feedforward.pipeline.solve_transition)
    seeds: tuple = ()  # (Motion, distance) pairs of the library to continue first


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
    """One transition's outcome. `from_cache`: no solve was needed (`source`: "cache" or
    "library"; "solved" when it was solved in this batch)."""

    stored: StoredTrajectory
    from_cache: bool
    wall_time: float
    source: str = "solved"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _solve_one(job: SolveJob) -> SolveOutcome:
    problem = _problem(job.transition, job.params, job.min_time)
    settings = job.settings
    progress = _log if job.verbose else (lambda _m: None)
    path = {"search": "full"}
    result = None
    if job.seeds:
        found, tried = continue_from_library(problem, job.seeds, settings, _log, job.choose)
        if found is not None:
            result, motion = found
            path = {
                "search": "continued",
                "from": motion.key,
                "from_shipped": motion.shipped,
                "from_params_hash": motion.record["params_hash"],
                "from_energy": motion.record["energy"],
            }
        elif settings.search == "library":
            raise SolveError(
                f"transition {job.transition.label}: none of the {len(tried)} library "
                "motion(s) with its boundary states continues to this problem; solve it with "
                "--search auto or --search full"
            )
    if job.guesses:  # the reverse pass: only the given starting points
        settings = dataclasses.replace(settings, explore=(), starts=0)
    try:
        if result is None:
            result = solve_transition(
                problem,
                settings,
                progress=progress,
                guesses=job.guesses,
                ceiling=None if job.choose is not None else job.ceiling,
                choose=job.choose,
            )
    except SolveError:
        if (
            job.guesses
        ):  # a reverse-pass start that leads nowhere is no error: the first pass stands
            return SolveOutcome(job.transition.number, None, None)
        raise
    sidecar = build_sidecar(result, job.settings.as_dict(), job.key)
    sidecar["path"] = path
    if job.choose is not None:
        sidecar["candidate_measure"] = job.choose.score(job.transition, result.trajectory)
    return SolveOutcome(job.transition.number, sidecar, result.sampled)


def _affordable(new: dict, old: dict, choose) -> bool:
    """A reverse-pass solution may replace the first pass's only within the candidate rule's
    energy cap (`max_price`) of it; without a rule the objective is the energy itself."""
    cap = getattr(choose, "max_price", None)
    return cap is None or float(new["energy"]) <= (1 + cap) * float(old["energy"])


def _objective(meta: dict) -> float:
    """What the kept solution minimises: the candidate rule's measure when there is one, else
    the sidecar's cost (J for fixed T, T + w_E J for free T)."""
    if "candidate_measure" in meta:
        return float(meta["candidate_measure"]["measure"])
    return float(meta["cost"])


def _reverse_job(job: SolveJob, first: dict, by_edge: dict, params) -> SolveJob | None:
    """The job re-solving `job`'s transition from the time-reversed first-pass solution of its
    reverse transition (with little friction the reversal is nearly feasible): local optima
    found for one direction are offered to the other. None until both are solved; its coarse
    motions are refined only when they may beat the first pass (`ceiling`)."""
    tr = job.transition
    partner = by_edge.get((tr.end.index, tr.start.index))
    if partner is None or partner.number not in first or tr.number not in first:
        return None
    rev = first[partner.number].stored.knots.time_reversed(params)
    label = f"time-reversed solution of transition {partner.number}"
    ceiling = _objective(first[tr.number].stored.meta)
    return dataclasses.replace(job, guesses=((label, rev),), ceiling=ceiling, seeds=())


def _prepare(todo: list[SolveJob]):
    """A function building, in this process, the coarse NLPs every job explores with."""

    def prepare() -> None:
        from rdip.feedforward.transcription import get_transcription

        for job in todo:
            problem = _problem(job.transition, job.params, job.min_time)
            s = job.settings
            for name in {*s.explore, s.final}:
                tr = get_transcription(name)
                nlp = tr.nlp(s.n_coarse, problem.limited_states(), problem.f, hull=job.min_time)
                nlp.solver(s.max_iter)

    return prepare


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
    library_dir: Path | None = None,
) -> list[BatchItem]:
    """Solve (or take from the cache) every transition. `choose`: the candidate rule (None:
    the lowest cost; else an object with `score` and `key()`, part of the cache key). Raises
    the first SolveError; every
    transition solved before it is in the cache already (stored as each is verified). A cache
    that cannot be used, or an entry that fails its checks, is one warning line on `progress`
    (solving without it). Returns the items in the given order."""
    t0 = time.perf_counter()
    cache = open_cache(cache_dir, progress)
    candidate = None if choose is None else choose.key()
    library = None
    if settings.search != "full":
        library = open_library(cache.root if cache else None, progress, library_dir)
    items: dict[int, BatchItem] = {}
    todo = []
    for tr in transitions:
        extra = {} if candidate is None else {"candidate": candidate}
        key = cache_key(params, tr, {**settings.as_dict(), "min_time": min_time, **extra})
        problem = _problem(tr, params, min_time)
        hit = cache.lookup(key, problem, settings) if cache else None
        if hit is not None and settings.search == "full" and _path(hit.meta) != "full":
            hit = None  # the full search asked: a continued solve is no answer
        if hit is not None:
            items[tr.number] = BatchItem(hit, True, 0.0, "cache")
            progress(
                f"transition {tr.label}: from cache (key {key}; checksums and re-check "
                f"{1e3 * cache.last_check_s:.0f} ms)"
            )
            continue
        if library is not None:
            t1 = time.perf_counter()
            hit = library.exact(key, problem, settings, _rechecker(key, problem, settings))
            if hit is not None:
                items[tr.number] = BatchItem(hit, True, 0.0, "library")
                progress(
                    f"transition {tr.label}: from the shipped motion library (key {key}; "
                    f"checksums and re-check {1e3 * (time.perf_counter() - t1):.0f} ms)"
                )
                if cache is not None:  # a first run fills the user's cache (and library)
                    _store_stored(cache, key, hit, candidate)
                continue
        seeds = tuple(library.seeds(problem, candidate)) if library is not None else ()
        if settings.search == "library" and not seeds:
            raise SolveError(
                f"transition {tr.label}: no library motion joins its boundary states in "
                f"{'minimum' if min_time else 'fixed'}-time mode; solve it with --search auto "
                "or --search full"
            )
        todo.append(
            SolveJob(tr, params, settings, key, verbose, min_time, choose=choose, seeds=seeds)
        )
    keys = {job.transition.number: job.key for job in todo}

    def store(scratch: Path, number: int) -> None:
        if cache is not None:
            meta = items[number].stored.meta
            cache.store(keys[number], scratch, number, index_record(meta, candidate))

    by_edge = {(j.transition.start.index, j.transition.end.index): j.transition for j in todo}
    jobs = {j.transition.number: j for j in todo}
    # Most expensive first keeps both cores busy to the end (longer T, more work).
    order = sorted(todo, key=lambda j: -j.transition.T) if workers > 1 else todo
    with (
        tempfile.TemporaryDirectory(prefix="rdip-solve-") as scratch,
        JobRunner(_solve_one, min(workers, len(todo)), _prepare(todo)) as runner,
    ):
        scratch = Path(scratch)
        first: dict[int, BatchItem] = {}  # the first pass: the reversed guesses come from it
        reverse: set[int] = set()
        skipped: set[int] = set()
        for job in order:
            runner.submit(job)
        for job, out in runner.results():
            number = out.number
            if not job.guesses:
                progress(_done_line(out.sidecar, out.sidecar["pipeline_wall_time_s"]))
                write_trajectory(scratch, number, out.sampled, out.sidecar)
                first[number] = items[number] = BatchItem(
                    read_trajectory(scratch / csv_name(number)), False, out.seconds
                )
                store(scratch, number)
                if _path(out.sidecar) != "full":
                    skipped.add(number)  # a continued motion: the library offered the others
                for k in sorted(jobs.keys() - reverse - skipped):  # this may complete a pair
                    rj = _reverse_job(jobs[k], first, by_edge, params)
                    if rj is not None:
                        reverse.add(k)
                        runner.submit(rj)
                continue
            if out.sidecar is None:  # a reverse-pass start that led nowhere
                continue
            sidecar, old = out.sidecar, first[number].stored.meta
            if _objective(sidecar) < _objective(old) * (1 - 1e-4) and _affordable(
                sidecar, old, jobs[number].choose
            ):
                sidecar["kept"] += (
                    f"; reverse pass improved the first pass's "
                    f"{_objective(old):.4g} to {_objective(sidecar):.4g}"
                )
                sidecar["attempts"] = old["attempts"] + sidecar["attempts"]
                sidecar["pipeline_wall_time_s"] += old["pipeline_wall_time_s"]
                write_trajectory(scratch, number, out.sampled, sidecar)
                progress(
                    f"transition {number}: reverse pass improved {_objective(old):.4g} -> "
                    f"{_objective(sidecar):.4g}"
                )
                items[number] = BatchItem(
                    read_trajectory(scratch / csv_name(number)),
                    False,
                    first[number].wall_time + out.seconds,
                )
                store(scratch, number)
    if reverse:
        progress(
            f"reverse pass: {len(reverse)} transition(s) re-solved from the time-reversed "
            f"solution of their reverse transition"
        )
    progress(
        f"{len(transitions)} transitions ready in {time.perf_counter() - t0:.1f} s "
        f"({sum(1 for i in items.values() if i.from_cache)} from cache)"
    )
    return [items[tr.number] for tr in transitions]


def _path(meta: dict) -> str:
    """How a sidecar's solution was found: "full" (the multi-start search) or "continued"."""
    path = meta.get("path")
    return path.get("search", "full") if isinstance(path, dict) else "full"


def _rechecker(key: str, problem, settings):
    """The solve cache's checks of an entry, for a library motion taken as the answer."""
    from rdip.feedforward.cache import check_stored

    return lambda stored: check_stored(stored, key, problem, settings, stored.meta)


def _store_stored(cache, key: str, stored: StoredTrajectory, candidate) -> None:
    with tempfile.TemporaryDirectory(prefix="rdip-library-") as scratch:
        write_trajectory(Path(scratch), stored.number, stored.sampled, stored.meta)
        cache.store(key, Path(scratch), stored.number, index_record(stored.meta, candidate))


def write_items(directory: Path, items: list[BatchItem]) -> None:
    """Write each item's CSV and sidecar into `directory` (normally a staging folder)."""
    for item in items:
        write_trajectory(directory, item.stored.number, item.stored.sampled, item.stored.meta)


SOLVE_KIND = "solve"  # the folder of `rdip solve --out`: its marker's kind
SOLVE_SUMMARY = "solve_summary.txt"  # the table `rdip solve` prints
FIGURE_STATES = "figure8_states.png"  # the paper's Figure 8 (one transition's states)
FIGURE_INPUTS = "figure9_inputs.png"  # the paper's Figure 9 (every transition's input)


def write_solve_folder(
    out: Path, items: list[BatchItem], table: str, finish=None, force=False, cache_dir=None
) -> None:
    """The solve folder (complete or absent): each item's trajectory file and sidecar, the
    table, then `finish(stage)` (the figures: rdip.viz.feedforward.write_solve_figures)."""
    from rdip.core.fileio import atomic_write_text
    from rdip.core.outputs import output_folder

    with output_folder(Path(out), SOLVE_KIND, force, cache_dir) as stage:
        write_items(stage, items)
        atomic_write_text(stage / SOLVE_SUMMARY, table + "\n")
        if finish is not None:
            finish(stage)


def _done_line(sidecar: dict | None, seconds: float) -> str:
    if sidecar is None:
        return "a reverse-pass solve found no verified solution"
    v = sidecar["verification"]
    return (
        f"transition {sidecar['transition']['number']:>2}: solved and verified, "
        f"J = {sidecar['energy']:.2f}, {sidecar['transcription']} N = {sidecar['n_segments']}, "
        f"dynamics error {v['dynamics_error_angles_rad']:.1e} rad ({seconds:.1f} s)"
    )


def default_workers() -> int:
    return max(1, min(os.cpu_count() or 1, 4))
