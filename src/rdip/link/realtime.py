"""Best-effort real-time conditions for a process that keeps a 1 kHz cycle (the host over a
real-time rig, the virtual rig in real time): the FIFO real-time scheduler when the process
may use it, and no garbage-collector pauses during the cycle (the loop makes no reference
cycles; a collection of the full heap takes milliseconds)."""

from __future__ import annotations

import contextlib
import gc
import os

RT_PRIORITY = 40  # SCHED_FIFO priority: above every normal task, below the kernel's own threads


def settle_heap() -> None:
    """Collect now and exempt what survives from later collections. It takes milliseconds on a
    large heap: call it before a rig starts its watchdog (before the handshake)."""
    gc.collect()
    gc.freeze()


@contextlib.contextmanager
def realtime(enabled: bool = True):
    """Within the block: SCHED_FIFO (if permitted) and the collector off; restored after.
    Fast after `settle_heap`.
    Yields what was obtained, e.g. 'SCHED_FIFO 40, gc off' or 'normal scheduler (not
    permitted), gc off'."""
    if not enabled:
        yield "normal scheduler, gc on"
        return
    old_policy = old_param = None
    got = "normal scheduler (not available)"
    if hasattr(os, "sched_setscheduler"):
        try:
            old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
            got = f"SCHED_FIFO {RT_PRIORITY}"
        except (PermissionError, OSError):
            old_policy = None
            got = "normal scheduler (SCHED_FIFO not permitted)"
    was_enabled = gc.isenabled()
    settle_heap()
    gc.disable()
    try:
        yield got + ", gc off"
    finally:
        if was_enabled:
            gc.enable()
        gc.unfreeze()
        if old_policy is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old_policy, old_param)
