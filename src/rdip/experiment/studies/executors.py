"""Where the Monte Carlo trials run (`rdip montecarlo --scheduler`; docs/reference/scaling.md):

    local       a process pool on this machine, `workers` processes (the default)
    serial      one trial after another in this process (debugging, tests)
    local-dask  a dask.distributed LocalCluster of `workers` single-threaded processes, started
                for the run and closed after it
    ADDRESS     a running Dask scheduler: tcp://HOST:PORT (also tls://, ws://, wss://), or the
                path of the JSON scheduler file it wrote (`dask scheduler --scheduler-file F`)

`run_jobs(fn, shared, jobs, ...)` calls `fn(shared, job)` for every job and returns the
results in job order. `shared` (for the Monte Carlo: the schedule tables, ~20 MB) reaches each
worker once: forked into the pool, or `client.scatter(..., broadcast=True)`; a task carries
only its batch of jobs. Batches are gathered as they complete, with progress lines. The result
of a job depends only on `shared` and the job, never on the executor or the completion order.

Dask is an optional dependency (`pip install 'rdip[dask]'`), imported only when asked for.
"""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rdip.core.errors import RdipError

KEYWORDS = ("local", "serial", "local-dask")
DASK_INSTALL = "pip install 'rdip[dask]' (or: pip install 'dask[distributed]>=2024.1')"
_ADDRESS = re.compile(r"(tcp|tls|ws|wss)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(\d{1,5})")
# Batching: a trial costs ~2 s and a Dask task ~2-4 ms of scheduling and transfer
# (docs/reference/scaling.md), so even one trial per task wastes < 0.3 %. Batches of a few trials cut the
# task count for 1e5-trial studies; at least TASKS_PER_SLOT tasks per worker keep the load
# balanced and the progress smooth, and MAX_BATCH (~15 s of work) bounds what a lost worker
# takes with it.
MAX_BATCH = 8
TASKS_PER_SLOT = 4
# A Dask worker's statistical profiler samples the task thread's stack every 10 ms and its event
# loop ticks every 20 ms, each taking the GIL from the trial; turning both off raised local-dask
# from 0.72x to 0.82x the local pool's tours/min (docs/reference/scaling.md). A cluster started for the run
# needs neither.
LOCAL_DASK_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
}
CONNECT_TIMEOUT_S = 30  # reaching a scheduler
WORKER_WAIT_S = 600  # for the first worker of a cluster (a batch system may queue its jobs)


@dataclass(frozen=True)
class Scheduler:
    """A parsed --scheduler: `kind` one of KEYWORDS, 'address' or 'file'; `target` the address
    or scheduler-file path."""

    kind: str
    target: str = ""

    @property
    def uses_dask(self) -> bool:
        return self.kind not in ("local", "serial")

    def describe(self, workers: int = 0) -> str:
        return {
            "local": f"local process pool, {workers} worker(s)",
            "serial": "serial, in this process",
            "local-dask": f"local Dask cluster, {workers} worker(s)",
            "address": f"Dask scheduler {self.target}",
            "file": f"Dask scheduler of {self.target}",
        }[self.kind]


class SchedulerError(RdipError, ValueError):
    """A --scheduler that is no keyword, address or scheduler file, or Dask missing for it."""


def parse_scheduler(text: str) -> Scheduler:
    """A keyword, an address or an existing scheduler file; SchedulerError for anything else
    and, for a Dask scheduler, when Dask is not installed (the message says what to install)."""
    want = f"{', '.join(KEYWORDS)}, a Dask scheduler address tcp://HOST:PORT or a scheduler file"
    if text in KEYWORDS:
        sched = Scheduler(text)
    elif "://" in text:
        m = _ADDRESS.fullmatch(text)
        if not m or not 1 <= int(m.group(3)) <= 65535:
            raise SchedulerError(f"expected {want}, got {text!r}")
        sched = Scheduler("address", text)
    elif Path(text).is_file():
        file_address(text)  # a file that is no scheduler file fails now, not after the solve
        sched = Scheduler("file", text)
    else:
        raise SchedulerError(f"expected {want} (no such file), got {text!r}")
    if sched.uses_dask:
        try:
            require_dask()
        except RdipError as e:
            raise SchedulerError(str(e)) from None
    return sched


def file_address(path: str) -> str:
    """The address in a Dask scheduler file (JSON with "address"), or SchedulerError."""
    import json

    try:
        address = json.loads(Path(path).read_text())["address"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SchedulerError(f"{path}: not a readable Dask scheduler file ({_line(e)})") from None
    if not isinstance(address, str) or not _ADDRESS.fullmatch(address):
        raise SchedulerError(f"{path}: not a Dask scheduler file (address {address!r})")
    return address


def scheduler_arg(text: str) -> Scheduler:
    """argparse `type=` of --scheduler: parse_scheduler, its error the one-line parse error."""
    import argparse

    try:
        return parse_scheduler(text)
    except SchedulerError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def require_dask():
    """The `distributed` module, or an RdipError saying what to install."""
    try:
        import distributed
    except ImportError as e:
        raise RdipError(f"a Dask scheduler needs dask[distributed] ({e}): {DASK_INSTALL}") from None
    return distributed


class TrialFailed(Exception):
    """Raised where a job ran (a worker) when `fn` raised: the job's index and the error as one
    line, so the caller can name the job (the original traceback stays on the worker)."""

    def __init__(self, index: int, message: str):
        super().__init__(index, message)
        self.index, self.message = index, message


def run_batch(
    fn: Callable, shared, batch: Sequence[tuple[int, object]]
) -> list[tuple[int, object]]:
    """[(index, fn(shared, job))] for a batch [(index, job)]; TrialFailed on the first error."""
    out = []
    for index, job in batch:
        try:
            out.append((index, fn(shared, job)))
        except Exception as e:  # any error of a trial: report which one, in one line
            raise TrialFailed(index, _line(e)) from None
    return out


def batch_size(total: int, slots: int) -> int:
    """Jobs per task for `total` jobs on `slots` parallel workers (see MAX_BATCH)."""
    return max(1, min(MAX_BATCH, math.ceil(total / (TASKS_PER_SLOT * max(1, slots)))))


def batches(n: int, size: int) -> list[list[int]]:
    return [list(range(i, min(n, i + size))) for i in range(0, n, size)]


class Progress:
    """One line about every 5 % of the jobs: done / total, rate, elapsed, time left."""

    def __init__(self, total: int, progress: Callable[[str], None], noun: str = "tours"):
        self.total, self.progress, self.noun = total, progress, noun
        self.done, self.t0 = 0, time.perf_counter()
        self.step = max(1, total // 20)

    def add(self, n: int) -> None:
        before, self.done = self.done, self.done + n
        if self.done // self.step > before // self.step or self.done == self.total:
            el = time.perf_counter() - self.t0
            rate = self.done / el if el > 0 else math.inf
            left = (self.total - self.done) / rate if rate > 0 else math.inf
            self.progress(
                f"  {self.done}/{self.total} {self.noun} ({100 * self.done / self.total:.0f} %), "
                f"{rate:.2f} {self.noun}/s, {el:.0f} s elapsed, ~{left:.0f} s left"
            )


def run_jobs(
    fn: Callable,
    shared,
    jobs: Sequence,
    scheduler: Scheduler,
    workers: int,
    describe: Callable[[object], str],
    progress: Callable[[str], None] = print,
    batch: int | None = None,
) -> list:
    """[fn(shared, job) for job in jobs], computed on `scheduler` (`workers`: processes of the
    local pool or the local Dask cluster; a remote cluster has its own). `describe(job)` names a
    job in errors: a job that raises is an RdipError '<describe(job)> failed: <error>'.
    `batch`: jobs per task (default `batch_size`)."""
    if not jobs:
        return []
    out: list = [None] * len(jobs)
    prog = Progress(len(jobs), progress)
    if scheduler.kind == "serial" or (scheduler.kind == "local" and workers <= 1):
        for idx in batches(len(jobs), batch or 1):  # in-process: no cost per batch
            _gather(
                out, jobs, describe, prog, lambda idx=idx: run_batch(fn, shared, _pairs(jobs, idx))
            )
    elif scheduler.kind == "local":
        _run_pool(fn, shared, jobs, workers, describe, prog, batch, out)
    else:
        _run_dask(fn, shared, jobs, scheduler, workers, describe, prog, batch, out)
    return out


def _pairs(jobs: Sequence, idx: list[int]) -> list[tuple[int, object]]:
    return [(i, jobs[i]) for i in idx]


def _span(describe, jobs: Sequence, idx: list[int]) -> str:
    """The jobs of a batch by name: 'A' or 'A .. B'."""
    first, last = describe(jobs[idx[0]]), describe(jobs[idx[-1]])
    return first if len(idx) == 1 else f"{first} .. {last}"


def _line(e: BaseException) -> str:
    return " ".join(f"{type(e).__name__}: {e}".split())


def _gather(out: list, jobs: Sequence, describe, prog: Progress, result: Callable) -> None:
    """Store the results of one batch (`result()` returns them or raises) into `out`."""
    try:
        pairs = result()
    except TrialFailed as e:
        raise RdipError(f"{describe(jobs[e.index])} failed: {e.message}") from None
    for i, r in pairs:
        out[i] = r
    prog.add(len(pairs))


_SHARED: dict = {}


def _pool_init(fn, shared) -> None:
    _SHARED.update(fn=fn, shared=shared)


def _pool_batch(batch):
    return run_batch(_SHARED["fn"], _SHARED["shared"], batch)


def _run_pool(fn, shared, jobs, workers, describe, prog, batch, out) -> None:
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    from rdip.core.processes import process_pool

    size = batch or batch_size(len(jobs), workers)
    # fork: the workers inherit `shared` without pickling it (spawn pickles it once per worker)
    with process_pool(workers, _pool_init, (fn, shared)) as pool:
        futures = {
            pool.submit(_pool_batch, _pairs(jobs, idx)): idx for idx in batches(len(jobs), size)
        }
        try:
            for f in as_completed(futures):
                try:
                    _gather(out, jobs, describe, prog, f.result)
                except BrokenProcessPool:  # every pending batch gets it: name none of them
                    raise RdipError(
                        "a worker process of the local pool died (killed, or out of memory); "
                        "--scheduler local-dask reruns the trials of a lost worker"
                    ) from None
        finally:
            for f in futures:
                f.cancel()


def _versions() -> dict:
    """What a trial's figures depend on besides its inputs (run on each Dask worker)."""
    import platform

    import numpy
    import scipy

    import rdip

    return {
        "rdip": rdip.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
    }


def _check_versions(client) -> dict:
    """{worker address: versions}, or RdipError when a worker cannot import rdip or runs other
    versions than this process (they may change the figures of a seeded trial)."""
    mine = _versions()
    try:
        theirs = client.run(_versions)
    except Exception as e:  # typically: rdip not importable on the workers
        raise RdipError(
            f"the Dask workers cannot run rdip's trials ({_line(e)}); install this rdip and its "
            "dependencies on every worker"
        ) from None
    for addr, v in theirs.items():
        diff = [f"{k} {v.get(k)} (here {mine[k]})" for k in mine if v.get(k) != mine[k]]
        if diff:
            raise RdipError(f"the Dask worker {addr} runs {', '.join(diff)}: install the same")
    return theirs


def nbytes(obj) -> int:
    """Pickled size of `obj` [bytes], NumPy buffers counted without being copied."""
    import pickle

    extra = []
    head = pickle.dumps(obj, protocol=5, buffer_callback=extra.append)
    return len(head) + sum(b.raw().nbytes for b in extra)


@contextlib.contextmanager
def _ignoring_sigint():
    import signal

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _client(distributed, scheduler: Scheduler, workers: int, stack):
    """A Client for `scheduler` (for local-dask: of a LocalCluster started here), closed by
    `stack`."""
    import logging

    if scheduler.kind == "local-dask":
        import dask

        # the workers start with SIGINT ignored (kept across their exec): a Ctrl-C is for this
        # process, which closes the cluster; each worker would print a traceback of its own
        with dask.config.set(LOCAL_DASK_CONFIG), _ignoring_sigint():
            cluster = stack.enter_context(
                distributed.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,  # a trial is single-threaded NumPy on 7 x 7 matrices
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            )
        return stack.enter_context(distributed.Client(cluster))
    # a scheduler file read here, not by Dask: it waits for a missing file and fails obscurely on
    # a broken one; read now, not at parse time, as a restarted scheduler rewrites it
    address = scheduler.target if scheduler.kind == "address" else file_address(scheduler.target)
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        raise RdipError(f"cannot reach the {scheduler.describe()}: {_line(e)}") from None
    return stack.enter_context(client)


def _run_dask(fn, shared, jobs, scheduler, workers, describe, prog, batch, out) -> None:
    import contextlib

    distributed = require_dask()
    with contextlib.ExitStack() as stack:
        client = _client(distributed, scheduler, workers, stack)
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            raise RdipError(
                f"no worker joined the {scheduler.describe()} in {WORKER_WAIT_S} s"
            ) from None
        theirs = _check_versions(client)
        slots = sum(client.nthreads().values())
        t0 = time.perf_counter()
        shared_f = client.scatter(shared, broadcast=True, hash=False)
        size = batch or batch_size(len(jobs), slots)
        prog.progress(
            f"  dask: {len(theirs)} worker(s), {slots} thread(s); the trials' inputs "
            f"({nbytes(shared) / 1e6:.1f} MB) sent once to each in "
            f"{time.perf_counter() - t0:.1f} s; {size} trial(s) per task"
        )
        futures = {
            client.submit(run_batch, fn, shared_f, _pairs(jobs, idx), pure=False): idx
            for idx in batches(len(jobs), size)
        }
        for f in distributed.as_completed(futures):
            try:
                _gather(out, jobs, describe, prog, f.result)
            except RdipError:
                raise
            except Exception as e:  # a worker lost more often than Dask retries, a lost scheduler
                span = _span(describe, jobs, futures[f])
                raise RdipError(f"{span} could not be run: {_line(e)}") from None
