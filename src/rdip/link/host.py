"""The host's 1 kHz loop over a link, clocked by the rig's SAMPLEs: the same schedule,
estimator, controller and supervisor as the simulation (rdip.experiment.flight.loop), and the host's
watchdog on the link.

For every SAMPLE k: counts -> angles, u = controller.step(k, y), COMMAND(k, u, RUN); the rig
applies it over its next period (the one-sample delay the controller compensates). After the
last sample of the schedule the host sends DISABLE.

The host stops safely (docs/reference/protocol.md#safe-stop) on:
  link      a corrupt frame, a sample lost (sequence gap), duplicated or out of order, a sample
            later than `late_s` after the previous, no sample for `lost_s` (the link is lost),
            a frame of another type: the controller records the fault (`stop`), the host
            answers every further SAMPLE with mode BRAKE (the rig brakes the arm to rest with
            its own law and its own arm rate, which a stale host estimate cannot beat), and
            sends DISABLE once the rig reports ST_AT_REST or `stop_s` has passed;
  rig       the rig stopped on its own (its watchdog or its limit): recorded, then as above;
  control   the controller's own supervisor: its brake commands go out as RUN commands, as
            in the simulation, and DISABLE once it reports the arm at rest.
  operator  an interrupt (Ctrl-C, SIGTERM, SIGHUP): as a link fault, then the interrupt goes on
            (a second one leaves the brake to the rig's watchdog).
The log holds the samples received in order up to the stop's end (a gap ends it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rdip.core.errors import Terminated
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.core.model import NX
from rdip.experiment.flight.loop import MODES, ExperimentLog, fault_record
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Schedule
from rdip.link import messages as m
from rdip.link.timing import LinkStats
from rdip.link.transport import Link, LinkError

RIG_STOPS = m.ST_WATCHDOG | m.ST_LIMIT


@dataclass(frozen=True)
class HostTimeouts:
    """late_s: a SAMPLE later than this after the previous one is late; lost_s: no SAMPLE for
    this long and the link is lost; stop_s: after a stop, how long to wait for the rig to
    report the arm at rest before disabling it anyway [s]."""

    late_s: float = 0.020  # = the rig watchdog asked for by default: a stall it would not survive
    lost_s: float = 0.100
    stop_s: float = 5.0

    @classmethod
    def lockstep(cls) -> HostTimeouts:
        """A lockstep rig waits for the host, so wall-clock gaps are the host's own pauses."""
        return cls(late_s=2.0, lost_s=5.0, stop_s=5.0)


@dataclass
class Flight:
    """One flight over a link: the log (rdip.experiment.flight.loop.ExperimentLog; its x_true holds
    the measured angles and the estimated rates: a real rig's truth is unknown), the link's
    counters, and how it ended: `stop` None (the tour was flown) or a dict with `by`
    ('link', 'rig', 'controller'), `reason`, `sample`."""

    log: ExperimentLog
    stats: LinkStats
    stop: dict | None
    status: np.ndarray  # (K,) the rig's status flags per logged sample


def fly(
    link: Link,
    schedule: Schedule,
    controller: TransitionController,
    timeouts: HostTimeouts,
    progress=None,
    lockstep: bool = False,
) -> Flight:
    """Fly the schedule over `link` (handshake done; `lockstep`: the rig waits for each
    answer). `progress(k, n)` about every second. A real-time rig's samples that queued up
    while the host was held up are all run through the controller, but only the newest is
    answered (the rig accepts only the answer to its last sample)."""
    n = schedule.n_steps
    y_log = np.empty((n, 3))
    xe, xr = np.empty((n, NX)), np.empty((n, NX))
    u_log, ua_log = np.empty(n), np.empty(n)
    mode = np.empty(n, dtype=np.int8)
    trn = np.zeros(n, dtype=np.int16)
    status = np.zeros(n, dtype=np.uint16)
    mode_index = {name: i for i, name in enumerate(MODES)}
    stats = LinkStats()
    every = int(round(1.0 / schedule.dt))
    expected = 0  # the next sequence number
    rows = 0  # samples logged, in order from 0
    gap = False  # a sample was lost: nothing more is logged
    stop: dict | None = None
    stop_t = 0.0
    at_rest_k = None
    last_arrival = None
    behind = not lockstep  # a lockstep rig waits for every answer

    def halt(by: str, reason: str, k: int) -> None:
        nonlocal stop, stop_t
        if stop is not None:
            return
        stop = {"by": by, "reason": reason, "sample": k, "time_s": round(k * schedule.dt, 9)}
        stop_t = time.monotonic()
        if by != "controller":
            controller.stop(k, reason)

    interrupted: BaseException | None = None
    while True:
        try:
            try:
                msg = link.recv(timeouts.lost_s)
            except m.FrameError as e:
                stats.corrupt += 1
                halt("link", f"link: a corrupt frame after sample {expected - 1} ({e})", rows)
                continue
            except LinkError as e:
                halt("link", f"link: {e}", rows)
                break
            now = time.perf_counter()
            if msg is None:
                halt(
                    "link",
                    f"link: no sample from the rig for {1e3 * timeouts.lost_s:.0f} ms after sample "
                    f"{expected - 1} (the link is lost)",
                    rows,
                )
                break
            if not isinstance(msg, m.Sample):
                stats.unexpected += 1
                halt("link", f"link: a {type(msg).__name__} frame during the run", rows)
                continue
            k = msg.seq
            if k < expected:
                stats.out_of_order += 1
                halt(
                    "link",
                    f"link: sample {k} arrived after sample {expected - 1} (duplicated or out of "
                    "order)",
                    rows,
                )
                continue  # not answered: the rig's watchdog sees only answers to its last sample
            if k > expected:
                stats.lost += k - expected
                gap = True
                halt("link", f"link: samples {expected}..{k - 1} were lost", rows)
            if last_arrival is not None and stop is None:
                interval = now - last_arrival
                stats.interval_us.append(1e6 * interval)
                if interval > timeouts.late_s:
                    stats.late += 1
                    halt(
                        "link",
                        f"link: sample {k} arrived {1e3 * interval:.1f} ms after the one before "
                        f"(late; the limit is {1e3 * timeouts.late_s:g} ms)",
                        rows,
                    )
            last_arrival = now
            expected = k + 1
            stats.samples += 1
            st = msg.status
            stats.rig_missed += bool(st & m.ST_MISSED)
            stats.rig_bad_frames += bool(st & m.ST_BAD_FRAME)
            if st & RIG_STOPS:
                why = (
                    "its watchdog (no valid command in time)" if st & m.ST_WATCHDOG else "its limit"
                )
                halt("rig", f"rig: the rig stopped the arm on its own: {why}", rows)
            if k >= n:  # the tour is over
                link.send(m.Command(k, 0.0, m.MODE_DISABLE))
                stats.commands += 1
                break
            y = np.asarray(msg.counts, dtype=float) * ENCODER_RESOLUTION
            u = controller.step(k, y)
            if not gap and k == rows:
                y_log[k], xe[k], xr[k] = y, controller.x_est, controller.x_ref
                u_log[k], ua_log[k], status[k] = u, msg.u_applied, st
                mode[k] = mode_index[controller.mode]
                ph, _ = schedule.at(k)
                trn[k] = ph.transition or 0
                rows = k + 1
            if controller.fault is not None and stop is None:
                halt("controller", controller.fault_reason or "controller fault", k)
            finished = False
            if stop is not None and stop["by"] != "controller":
                cmd = m.Command(k, u, m.MODE_BRAKE)
                if st & m.ST_AT_REST:
                    at_rest_k = k
                    finished = True
                elif time.monotonic() - stop_t > timeouts.stop_s:
                    finished = True
            elif not controller.drive_enabled:
                at_rest_k = k
                finished = True
            else:
                cmd = m.Command(k, u, m.MODE_RUN)
            if finished:
                cmd = m.Command(k, 0.0, m.MODE_DISABLE)
            elif behind and link.waiting():
                # A newer sample is already queued (the host was held up): the rig accepts only
                # the answer to its newest, so this one is skipped; the estimator saw it.
                stats.skipped += 1
                continue
            link.send(cmd)
            stats.commands += 1
            stats.latency_us.append(1e6 * (time.perf_counter() - now))
            if finished:
                break
            if progress is not None and k % every == 0:
                progress(k, n)
        except (KeyboardInterrupt, Terminated) as e:
            if interrupted is not None:  # a second one: leave the brake to the rig's watchdog
                raise
            # the operator stopped the host: the safe stop of a link fault (BRAKE until the
            # rig reports the arm at rest, then DISABLE), then the interrupt goes on
            interrupted = e
            halt("operator", "the operator interrupted the host", rows)
    if interrupted is not None:
        raise interrupted
    if stop is not None and rows and at_rest_k is not None:
        mode[rows - 1] = mode_index["stopped"]
    log = _log(schedule, rows, y_log, xe, xr, u_log, ua_log, mode, trn, controller, stop, at_rest_k)
    return Flight(log, stats, stop, status[:rows].copy())


def _log(schedule, rows, y, xe, xr, u, ua, mode, trn, controller, stop, at_rest_k):
    """The ExperimentLog of the first `rows` samples; x_true = measured angles + estimated
    rates and integral."""
    x_meas = xe[:rows].copy()
    x_meas[:, :3] = y[:rows]
    fault = None
    if controller.fault is not None and rows:
        fault = fault_record(controller, x_meas)
        if stop is not None and stop["by"] != "controller":
            fault["at_rest_s"] = None if at_rest_k is None else round(at_rest_k * schedule.dt, 9)
            fault["arm_rate_source"] = "the rig's own (mode BRAKE)"
    return ExperimentLog(
        t=np.arange(rows) * schedule.dt,
        y=y[:rows].copy(),
        x_true=x_meas,
        x_est=xe[:rows].copy(),
        x_ref=xr[:rows].copy(),
        u=u[:rows].copy(),
        u_actual=ua[:rows].copy(),
        mode=mode[:rows].copy(),
        transition=trn[:rows].copy(),
        fault_reason=None if stop is None else stop["reason"],
        fault=fault,
    )
