"""Run solve jobs on worker processes (or in this process) and yield each as it finishes.

One pool serves a whole batch, so that jobs added while it runs (the reverse pass, submitted as
soon as both directions of an edge are solved) keep both cores busy instead of waiting at a
barrier, and each worker keeps the NLPs it has built. The NLPs every job explores with are built
before the workers fork, so no worker builds them again.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait

from rdip.core.processes import close_pool, open_pool


class JobRunner:
    """submit(job) queues a job; results() yields (job, outcome) as jobs finish, including jobs
    submitted while it runs. `solve(job)` must return an outcome with a `seconds` field (set
    here to the job's wall time). `workers <= 1`: in this process, in submission order."""

    def __init__(self, solve: Callable, workers: int, prepare: Callable[[], None] | None = None):
        self._solve = solve
        self._queue: list = []
        self._pending: dict[Future, tuple[object, float]] = {}
        self._pool = None
        if workers > 1:
            if prepare is not None:
                prepare()  # in the parent: inherited by every forked worker
            self._pool = open_pool(workers)

    def submit(self, job) -> None:
        if self._pool is None:
            self._queue.append(job)
        else:
            self._pending[self._pool.submit(self._solve, job)] = (job, time.perf_counter())

    def results(self) -> Iterator[tuple[object, object]]:
        while self._queue or self._pending:
            if self._pool is None:
                job = self._queue.pop(0)
                t = time.perf_counter()
                out = self._solve(job)
                yield job, dataclasses.replace(out, seconds=time.perf_counter() - t)
                continue
            done, _ = wait(self._pending, return_when=FIRST_COMPLETED)
            for fut in done:
                job, t = self._pending.pop(fut)
                out = fut.result()
                yield job, dataclasses.replace(out, seconds=time.perf_counter() - t)

    def __enter__(self) -> JobRunner:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if self._pool is not None:  # on an interrupt or error: kill the workers, do not wait
            close_pool(self._pool, failed=exc_type is not None)
