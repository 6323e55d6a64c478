"""Worker process pools that stop with their parent.

A Ctrl-C reaches every process of the terminal's group. Left to themselves the workers of a
`ProcessPoolExecutor` would turn it into an exception of the job they run, carry on with the
next job, and keep the parent waiting in `shutdown()` for minutes of solving. Here the workers
ignore SIGINT and take SIGTERM/SIGHUP by default (the parent's handlers, inherited through fork,
would raise inside a job), and when the parent leaves the pool on an exception (an interrupt, a
signal, an error) it kills them instead of waiting. Workers write nothing: every file is written
by the parent, so killing them loses no output.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor


def _start_worker(initializer: Callable | None, initargs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent answers Ctrl-C and stops us
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    if initializer is not None:
        initializer(*initargs)


def open_pool(
    workers: int, initializer: Callable | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A pool of `workers` processes, forked where the platform can (workers inherit what the
    parent prepared without pickling it). Close it with `close_pool`."""
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    return ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_start_worker, initargs=(initializer, initargs)
    )


def close_pool(pool: ProcessPoolExecutor, failed: bool) -> None:
    """Wait for the pool's workers (`failed` False), or cancel what is queued and kill them."""
    if not failed:
        pool.shutdown(wait=True)
        return
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in workers:
        with contextlib.suppress(OSError, ValueError):
            p.kill()
    for p in workers:
        with contextlib.suppress(OSError, ValueError, AssertionError):
            p.join(timeout=5)


@contextlib.contextmanager
def process_pool(
    workers: int, initializer: Callable | None = None, initargs: tuple = ()
) -> Iterator[ProcessPoolExecutor]:
    """`with process_pool(n) as pool:` — `open_pool`, closed by `close_pool` on the way out."""
    pool = open_pool(workers, initializer, initargs)
    try:
        yield pool
    except BaseException:
        close_pool(pool, failed=True)
        raise
    close_pool(pool, failed=False)
