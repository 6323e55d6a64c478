"""The virtual rig: a simulated plant behind the wire protocol, behaving like the hardware.

`VirtualRig(...).serve()` answers the host's HELLO, then samples at 1 kHz: each tick k (rig
time t_k = k period) it asks the rig side (rdip.link.rig_side.RigSide: its state machine and
watchdog) for the command and status, sends SAMPLE k (the encoder counts of the current state,
the command applied over [t_(k-1), t_k), the status), and steps the plant over [t_k, t_(k+1))
with that command. COMMAND k answers SAMPLE k and so applies from tick k + 1 on: exactly the
one-sample delay of rdip.experiment.flight.loop.run_experiment (delay_steps = 1), whose rng use the
rig repeats (parameter mismatch, then the plant, then one encoder read per sample), so a host
flying the same controller sees the same angles and computes the same commands. The counts
are always whole (round(reading / (2 pi / CPR)) of the plant's encoder reading, which carries
the profile's noise), also under a profile without quantisation. A repeat of the accepted
HELLO is answered again; any other unexpected frame counts as a bad one (ST_BAD_FRAME).

Timing: in lockstep the rig waits for COMMAND k before tick k + 1 (rig time follows the
host); when none comes within `lockstep_timeout` s of wall time the link counts as dropped
and the rig runs on in real time from there (its watchdog then latches a stop). In real time
the ticks follow wall-clock deadlines (rdip.link.rig_clock) and never wait for the host.

Exit codes (`RigReport.exit_code`): 0 the host disabled the drive; 1 stopped on request;
3 the host's HELLO was refused; 4 a latched stop (watchdog, limit, host BRAKE) came to rest
and no valid command came for `idle_exit` s; 5 no host (no HELLO within `hello_timeout` s, or
the link failed before the handshake).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rdip.core.hardware import ENCODER_CPR, SAMPLE_PERIOD
from rdip.link import messages as m
from rdip.link.rig_clock import RealTimeClock
from rdip.link.rig_port import open_rig_port
from rdip.link.rig_record import LogBuffer, RigReport
from rdip.link.rig_side import RigSide
from rdip.link.transport import Link, LinkError
from rdip.rig.kinds import make_plant
from rdip.rig.plant import PlantProfile, perturbed_params

PERIOD_US = round(SAMPLE_PERIOD * 1e6)
THETA_SPARE = 1.0  # rad beyond the catalogue's largest theta limit: the rig's last defence
POLL = 0.05  # s: how often a waiting rig looks at its stop request and timeouts
EXIT_DISABLED, EXIT_REQUEST, EXIT_REFUSED, EXIT_STOPPED, EXIT_NO_HOST = 0, 1, 3, 4, 5


def rig_limits(catalogue, profile: PlantProfile) -> tuple[float, float]:
    """The rig's own (theta_limit [rad], u_max [rad/s^2]): the catalogue's largest theta limit
    + THETA_SPARE; the profile's actuator limit if finite, else the catalogue's largest u."""
    theta = max(tr.limits.theta_max for tr in catalogue) + THETA_SPARE
    u = profile.accel_limit
    return theta, float(u if np.isfinite(u) else max(tr.limits.u_max for tr in catalogue))


def refusal_text(hello: m.Hello, own: m.RigInfo, verdict: int) -> str:
    """What the rig refused, with the host's and its own values."""
    parts = []
    if verdict & m.BAD_VERSION:
        parts.append(f"protocol version (host {hello.version}, rig {own.version})")
    if verdict & m.BAD_PERIOD:
        parts.append(f"sample period (host {hello.period_us} us, rig {own.period_us} us)")
    if verdict & m.BAD_CPR:
        h, r = (",".join(map(str, c)) for c in (hello.cpr, own.cpr))
        parts.append(f"encoder CPR (host {h}, rig {r})")
    if verdict & m.BAD_LIMITS:
        parts.append(
            f"limits (host asks |theta| <= {hello.theta_limit:g} rad, |u| <= {hello.u_max:g} "
            f"rad/s^2; rig allows {own.theta_limit:g} rad, {own.u_max:g} rad/s^2)"
        )
    return "; ".join(parts)


class VirtualRig:
    """A simulated rig serving the protocol on `link` (the rig's end). params, catalogue (x0 =
    its first transition's start, unless `x0`; the default limits), profile and seed build
    the plant as `rdip run` does. `cpr` (3,): the encoders' counts per revolution; the limits
    default to `rig_limits`. `tamper(seq, frame) -> [frames]`: what to send instead of each
    SAMPLE frame (for fault tests). Times in s unless named _ms."""

    def __init__(
        self,
        params,
        catalogue,
        profile: PlantProfile,
        seed: int,
        link: Link,
        lockstep: bool,
        plant_kind: str = "builtin",
        watchdog_ms: int = 20,
        cpr: tuple[int, int, int] = ENCODER_CPR,
        theta_limit: float | None = None,
        u_max: float | None = None,
        tamper: Callable[[int, bytes], list[bytes]] | None = None,
        lockstep_timeout: float = 2.0,
        idle_exit: float = 5.0,
        hello_timeout: float | None = None,
        refuse_linger: float = 2.0,
        x0: np.ndarray | None = None,
        keep_log: bool = True,
        say: Callable[[str], None] | None = None,
    ):
        rng = np.random.default_rng(seed)  # the same draws, in the same order, as run_tour
        x0 = catalogue.transitions[0].x0 if x0 is None else np.asarray(x0, dtype=float)
        self.plant = make_plant(
            plant_kind, perturbed_params(params, profile.mismatch, rng), profile, x0, rng
        )
        d_theta, d_u = rig_limits(catalogue, profile)
        self.own = m.RigInfo(
            period_us=PERIOD_US,
            cpr=tuple(int(c) for c in cpr),
            theta_limit=d_theta if theta_limit is None else float(theta_limit),
            u_max=d_u if u_max is None else float(u_max),
            watchdog_ms=int(watchdog_ms),
            flags=m.FLAG_SIMULATED | (m.FLAG_LOCKSTEP if lockstep else 0),
        )
        self.resolution = 2 * np.pi / np.asarray(self.own.cpr, dtype=float)
        self.link, self.lockstep, self.tamper = link, lockstep, tamper
        self.lockstep_timeout, self.idle_exit = lockstep_timeout, idle_exit
        self.hello_timeout, self.refuse_linger = hello_timeout, refuse_linger
        self.say = say or (lambda msg: None)
        self._log = LogBuffer(SAMPLE_PERIOD) if keep_log else None
        self._stop = threading.Event()
        self.rig: RigSide | None = None
        self.hello: m.Hello | None = None
        self.clock: RealTimeClock | None = None
        self._link_lost = False

    def request_stop(self) -> None:
        """Ask a serving rig to end at its next tick or poll (exit code 1; thread-safe)."""
        self._stop.set()

    # ---- the handshake ---------------------------------------------------------------------

    def _handshake(self, rep: RigReport) -> bool:
        """Answer HELLOs until one is accepted (True), or end the report (False). After a
        refusal the rig answers HELLOs for `refuse_linger` s (so the host hears why), then
        ends with EXIT_REFUSED."""
        t_start = time.monotonic()
        refused = None  # (time, hello, verdict) of the first refusal
        while not self._stop.is_set():
            now = time.monotonic()
            if refused and now - refused[0] > self.refuse_linger:
                _, hello, verdict = refused
                rep.verdict = verdict
                rep.exit_code = EXIT_REFUSED
                rep.reason = "refused the host's HELLO: " + refusal_text(hello, self.own, verdict)
                return False
            if not refused and self.hello_timeout and now - t_start > self.hello_timeout:
                rep.exit_code = EXIT_NO_HOST
                rep.reason = f"no host said HELLO within {self.hello_timeout:g} s"
                return False
            try:
                msg = self.link.recv(POLL)
            except m.FrameError:
                rep.bad_frames += 1  # noise before the handshake: counted, never flagged
                continue
            except LinkError as e:
                rep.exit_code, rep.reason = EXIT_NO_HOST, f"the link failed: {e}"
                return False
            if msg is None:
                continue
            if not isinstance(msg, m.Hello):
                rep.bad_frames += 1
                continue
            verdict = m.judge_hello(msg, self.own)
            # Once refused, never a yes: the rig will not start, whatever the host says next.
            said = verdict | (refused[2] if refused else 0)
            self._send(rep, dataclasses.replace(self.own, verdict=said).pack(), None)
            if refused is None and verdict:
                refused = (now, msg, verdict)
                self.say(f"refused the host's HELLO: {refusal_text(msg, self.own, verdict)}")
            elif refused is None:
                rep.verdict, self.hello = 0, msg
                return True
        rep.exit_code, rep.reason = EXIT_REQUEST, "stopped on request"
        return False

    # ---- receiving -------------------------------------------------------------------------

    def _receive(self, rep: RigReport, timeout: float, now_us: int) -> bool:
        """Take what arrives within `timeout` s, then whatever else is pending, stamped with
        rig time `now_us`; -> True once a valid command came."""
        valid = False
        while True:
            if self._link_lost:
                time.sleep(max(timeout, 0.0))
                return valid
            try:
                msg = self.link.recv(timeout)
            except m.FrameError:
                self.rig.bad_frame()
                timeout = 0.0
                continue
            except LinkError as e:
                self._link_lost = True  # from now on the watchdog decides
                self.say(f"the link failed ({e}); the rig runs on alone")
                continue
            if msg is None:
                return valid
            if isinstance(msg, m.Command):
                ok = self.rig.receive(msg, now_us)
                rep.commands += ok
                valid = valid or ok
            elif msg == self.hello:
                # The host repeats HELLO until it hears RIG_INFO: a repeat of the accepted one
                # is answered again, not held against it.
                self._send(rep, self.own.pack(), None)
            else:
                self.rig.bad_frame()
            timeout = 0.0

    def _send(self, rep: RigReport, payload: bytes, seq: int | None) -> None:
        frame = m.encode_frame(payload)
        frames = [frame] if seq is None or self.tamper is None else self.tamper(seq, frame)
        for f in frames:
            try:
                self.link.send_bytes(f)
            except LinkError:
                rep.send_failures += 1

    # ---- sampling --------------------------------------------------------------------------

    def serve(self) -> RigReport:
        """Handshake, then sample until the host disables the rig or a stop has come to rest
        and idled (see the module docstring). Closes the link. -> RigReport."""
        t_wall = time.monotonic()
        rep = RigReport(EXIT_REQUEST, "", self.lockstep)
        try:
            if self._handshake(rep):
                self.say(
                    f"host accepted ({'lockstep' if self.lockstep else 'real time'}, "
                    f"watchdog {self.own.watchdog_ms} ms)"
                )
                self._sample(rep)
        finally:
            self.link.close()
            rep.wall_s = time.monotonic() - t_wall
            if self.rig is not None:
                rep.missed, rep.bad_frames = self.rig.missed, rep.bad_frames + self.rig.bad_frames
            if self.clock is not None:
                rep.ticks = self.clock.stats.as_dict()
                rep.overruns = rep.ticks["overruns"]
            rep.send_failures += getattr(self.link, "dropped", 0)
            if self._log is not None:
                rep.log = self._log.log()
        return rep

    def _sample(self, rep: RigReport) -> None:
        own, plant = self.own, self.plant
        self.rig = rs = RigSide(own.theta_limit, own.u_max, own.watchdog_ms, start_us=0)
        if not self.lockstep:
            self.clock = RealTimeClock(SAMPLE_PERIOD)
        realtime = not self.lockstep
        u_prev = 0.0
        rest_us = None
        k = 0
        while True:
            now_us = k * PERIOD_US
            if realtime:
                # What arrives before tick k answers SAMPLE k - 1: stamped with its rig time.
                stamp = max(now_us - PERIOD_US, 0)
                self.clock.wait(k, lambda t, s=stamp: self._receive(rep, t, s))
            if self._stop.is_set():
                rep.exit_code, rep.reason = EXIT_REQUEST, "stopped on request"
                return
            x = plant.state
            u, status = rs.control(now_us, float(x[0]), float(x[3]), seq=k)
            u += 0.0  # the hold law gives -0.0 at rest; run_experiment applies +0.0 there
            y = plant.measure()  # the profile's noise: the same rng draws as run_experiment
            counts = _wrap_i32(np.round(y / self.resolution))
            sample = m.Sample(k & 0xFFFFFFFF, now_us, tuple(int(c) for c in counts), u_prev, status)
            self._send(rep, sample.pack(), k)
            rs.sent(k & 0xFFFFFFFF, now_us)
            rep.samples += 1
            if self._log is not None:
                self._log.add(x, counts, u_prev, plant.u_actual, status)
            if rs.state == "brake" and rep.stop is None:
                rep.stop = self._stop_record(rs, k)
                self.say(f"stopped at t = {k * SAMPLE_PERIOD:.3f} s: {rep.stop['reason']}")
            if rs.state == "disabled":
                rep.exit_code = EXIT_DISABLED
                rep.reason = f"the host disabled the rig at t = {k * SAMPLE_PERIOD:.3f} s"
                return
            if rs.state == "rest":
                if rest_us is None:
                    rest_us = now_us
                    rep.stop = rep.stop or self._stop_record(rs, k)
                    rep.stop.update(rest_sample=k, rest_t_s=round(k * SAMPLE_PERIOD, 6))
                idle_us = now_us - max(rs.last_valid_us, rest_us)
                if idle_us > self.idle_exit * 1e6:
                    rep.exit_code, rep.reason = EXIT_STOPPED, self._stopped_text(rep.stop)
                    return
            plant.step(u)
            u_prev = u
            k += 1
            if realtime:
                continue
            wait_until = time.monotonic() + self.lockstep_timeout
            while not self._receive(rep, min(POLL, wait_until - time.monotonic()), now_us):
                if self._stop.is_set():
                    break
                if time.monotonic() >= wait_until:
                    # The link counts as dropped: from here rig time follows the wall clock,
                    # so the watchdog sees the silence and latches a stop.
                    realtime, rep.realtime_from = True, k
                    self.clock = RealTimeClock(SAMPLE_PERIOD)
                    self.clock.start(k)
                    self.say(
                        f"no command for sample {k - 1} within {self.lockstep_timeout:g} s: "
                        "the rig runs on in real time"
                    )
                    break

    @staticmethod
    def _stop_record(rs: RigSide, k: int) -> dict:
        kind = (
            "watchdog"
            if rs.stop_flags & m.ST_WATCHDOG
            else "limit"
            if rs.stop_flags & m.ST_LIMIT
            else "brake"
        )
        return {
            "kind": kind,
            "reason": rs.stop_reason,
            "sample": k,
            "t_s": round(k * SAMPLE_PERIOD, 6),
            "rest_sample": None,
            "rest_t_s": None,
        }

    def _stopped_text(self, stop: dict) -> str:
        return (
            f"the rig stopped ({stop['kind']}) at t = {stop['t_s']:.3f} s (sample "
            f"{stop['sample']}): {stop['reason']}; the arm at rest from t = "
            f"{stop['rest_t_s']:.3f} s; no valid command for {self.idle_exit:g} s since"
        )


def _wrap_i32(counts: np.ndarray) -> np.ndarray:
    """Counts as a 32-bit encoder counter holds them (wrapping, not overflowing the frame)."""
    c = counts.astype(np.int64)
    return (c + (1 << 31)) % (1 << 32) - (1 << 31)


@dataclass
class RigResult:
    """Filled when a `start_virtual_rig` thread ends: its report, or the exception it raised;
    `rig` to `request_stop()` it."""

    rig: VirtualRig
    report: RigReport | None = None
    error: BaseException | None = None


def start_virtual_rig(port: str = "pty", allow_remote: bool = False, **kwargs):
    """Open `port` ('pty' or 'udp://127.0.0.1:0'), build a VirtualRig(link=..., **kwargs) and
    serve it in a daemon thread. -> (thread, address the host opens, RigResult)."""
    link = open_rig_port(port, allow_remote)
    try:
        rig = VirtualRig(link=link, **kwargs)
    except BaseException:
        link.close()
        raise
    result = RigResult(rig)

    def run():
        try:
            result.report = rig.serve()
        except BaseException as e:  # handed to the test that reads the result
            result.error = e

    thread = threading.Thread(target=run, name="virtual-rig", daemon=True)
    thread.start()
    return thread, link.address, result
