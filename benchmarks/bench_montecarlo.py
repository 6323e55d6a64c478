"""Benchmark of the Monte Carlo executors (rdip.experiment.studies.executors; docs/reference/scaling.md).

  throughput  tours per minute of `run_montecarlo` (+-5 %, the 65 s tour of --design, by default
              the default design, on the rig profile) on serial, the local process pool and a local Dask cluster, median of
              --repeats runs of --trials tours each, wall time from the call to the sorted
              results (a local Dask cluster's start and close included); ratios against the
              local pool of the same run
  cost        seconds per tour on one core (serial), bytes sent once per worker (the trials'
              inputs) and per task, result bytes per tour, a Dask worker's memory before and
              after running tours, the start of a local Dask cluster, and Dask's overhead per
              task (no-op tasks)

Needs the 12 trajectories: solves them first (or takes them from --cache). Prints Markdown.

    python benchmarks/bench_montecarlo.py --trials 12 --repeats 3 --workers 2
"""

from __future__ import annotations

import argparse
import operator
import pickle
import statistics
import time
from pathlib import Path

from rdip.core.params import Params
from rdip.design import DEFAULT_DESIGN, load_design
from rdip.experiment.studies import executors as ex
from rdip.experiment.studies import montecarlo as mc
from rdip.experiment.tour.run import plan_tour
from rdip.feedforward.cache import default_cache_dir
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import get_profile

LEVEL = 5.0
EXECUTORS = ("serial", "local", "local-dask")


def inputs(cache: Path, design: str) -> mc.TrialInputs:
    """The trials' inputs: the tour of `design` (a name or a file) on the paper's rig."""
    params, cat = Params(), load_catalogue()
    d = plan_tour(
        params, cat, SolverSettings(), cache, 2, quantised=True, continuous_gains=False,
        progress=lambda m: None, design=load_design(design),
    )  # fmt: skip
    return mc.TrialInputs(d.schedule, params, get_profile("rig"), cat.transitions[0].x0, 0)


def study_seconds(s: mc.TrialInputs, scheduler: str, trials: int, workers: int) -> float:
    t0 = time.perf_counter()
    mc.run_montecarlo(
        s.schedule, s.params, s.profile, s.x0, [LEVEL], trials, s.seed, workers,
        progress=lambda m: None, scheduler=scheduler,
    )  # fmt: skip
    return time.perf_counter() - t0


def rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 1e6


def dask_costs(s: mc.TrialInputs, tours: int, noop_tasks: int) -> dict:
    """A worker's memory idle / with the inputs / after `tours` tours, cluster start, and
    seconds per no-op task on a 2-worker local cluster."""
    import logging

    import distributed

    t0 = time.perf_counter()
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, dashboard_address=None, silence_logs=logging.ERROR
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.wait_for_workers(2)
        start = time.perf_counter() - t0
        idle = max(client.run(rss_mb).values())
        t0 = time.perf_counter()
        shared = client.scatter(s, broadcast=True, hash=False)
        scatter = time.perf_counter() - t0
        loaded = max(client.run(rss_mb).values())
        batch = [(i, (LEVEL, i)) for i in range(tours)]
        client.submit(ex.run_batch, mc._trial, shared, batch, pure=False).result()
        after = max(client.run(rss_mb).values())
        t0 = time.perf_counter()
        futures = [
            client.submit(ex.run_batch, operator.add, 0, [(i, i)], pure=False)
            for i in range(noop_tasks)
        ]
        client.gather(futures)
        noop = (time.perf_counter() - t0) / noop_tasks
    return dict(start=start, scatter=scatter, idle=idle, loaded=loaded, after=after, noop=noop)


def pool_noop(tasks: int) -> float:
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(abs, range(2)))  # workers up
        t0 = time.perf_counter()
        list(
            pool.map(
                ex.run_batch, [operator.add] * tasks, [0] * tasks, [[(i, i)] for i in range(tasks)]
            )
        )
        return (time.perf_counter() - t0) / tasks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=12, help="tours per run (default 12)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2, help="local pool / local Dask workers")
    ap.add_argument("--noop-tasks", type=int, default=400)
    ap.add_argument("--cache", type=Path, default=None, help="solve cache (default: the user's)")
    ap.add_argument("--design", default=DEFAULT_DESIGN, help=f"default {DEFAULT_DESIGN}")
    ap.add_argument(
        "--executors",
        default=",".join(EXECUTORS),
        help=f"comma-separated, local always included (default {','.join(EXECUTORS)})",
    )
    args = ap.parse_args()
    names = [n for n in EXECUTORS if n in args.executors.split(",") or n == "local"]
    s = inputs(args.cache or default_cache_dir(), args.design)

    med = {}
    for name in names:
        runs = [study_seconds(s, name, args.trials, args.workers) for _ in range(args.repeats)]
        med[name] = statistics.median(runs)
    d = dask_costs(s, 2, args.noop_tasks)
    batch = [(i, (LEVEL, i)) for i in range(ex.MAX_BATCH)]
    import cloudpickle

    task = len(cloudpickle.dumps((ex.run_batch, mc._trial, "key-of-the-inputs", batch)))
    task1 = len(cloudpickle.dumps((ex.run_batch, mc._trial, "key-of-the-inputs", batch[:1])))
    result = len(pickle.dumps(ex.run_batch(mc._trial, s, batch[:1])))

    n, w = args.trials, args.workers
    print(
        f"Throughput: design {args.design!r}, {n} tours per run, median of {args.repeats} "
        f"runs, {w} workers\n"
    )
    print("| executor | s per run | tours/min | vs local pool |")
    print("|---|---|---|---|")
    for name in names:
        print(
            f"| {name} | {med[name]:.1f} | {60 * n / med[name]:.1f} | "
            f"{med['local'] / med[name]:.2f}x |"
        )
    print("\nCost\n")
    print("| what | figure |")
    print("|---|---|")
    if "serial" in med:
        print(f"| one 65 s tour on one core (serial) | {med['serial'] / n:.2f} s |")
    print(f"| sent once per worker: the trials' inputs | {ex.nbytes(s) / 1e6:.1f} MB |")
    print(
        f"| pickled per task (function refs, key, batch): {ex.MAX_BATCH} / 1 tours | {task} / {task1} B |"
    )
    print(f"| returned per tour | {result} B |")
    print(
        f"| Dask worker memory: idle / with the inputs / after 2 tours | {d['idle']:.0f} / "
        f"{d['loaded']:.0f} / {d['after']:.0f} MB |"
    )
    print(
        f"| local Dask cluster start (2 workers) / scatter of the inputs | {d['start']:.1f} s / {d['scatter']:.2f} s |"
    )
    print(
        f"| overhead per task, no-op: Dask / local pool | {1e3 * d['noop']:.1f} ms / {1e3 * pool_noop(args.noop_tasks):.2f} ms |"
    )


if __name__ == "__main__":
    main()
