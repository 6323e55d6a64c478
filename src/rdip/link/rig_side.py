"""What the rig does with the commands it gets: the rig side of the protocol as a state machine,
with its watchdog. The Python reference of rdip/link/c/rdip_link.c's `rdip_rig_*` (the C
agrees with it sample for sample, tests/test_link_c.py); the virtual rig runs it.

States (`RigSide.state`):
    idle      after the handshake, before the first RUN: the rig holds the arm at rest
    run       a valid RUN command arrived for the last sample: u = clip(command, +-u_max)
    hold      mode HOLD: the rig holds the arm at rest, u ignored (not a stop)
    brake     a latched stop (mode BRAKE, the watchdog, or |theta| beyond theta_limit): the
              rig brakes the arm, u = -clip(w / tau, -u_max, u_max) from its own arm rate w
    rest      the braked arm has been at rest (|w| < rest_rate) for `rest_samples` samples:
              drive disabled, u = 0; only DISABLE is accepted from now on
    disabled  mode DISABLE: drive off, u = 0 (final; a virtual rig exits)

The watchdog: in idle, run and hold, when no valid command has arrived for `watchdog_ms`, the
rig latches a stop (ST_WATCHDOG). A valid command answers the last SAMPLE sent (its seq);
anything else is counted as a bad frame and does not feed the watchdog; only DISABLE is obeyed
whenever it comes.
"""

from __future__ import annotations

from rdip.feedback.supervisor import BRAKE_TAU, REST_RATE, REST_SAMPLES
from rdip.link import messages as m

LATCHED = ("brake", "rest", "disabled")


class RigSide:
    """The rig's half of the protocol. Call `sent(seq, now_us)` after each SAMPLE, `receive`
    with each COMMAND (or `bad_frame()`), and `control(now_us, theta, w)` once per sample
    before the drive's next period: it returns the arm command to apply [rad/s^2] and the
    status flags of the next SAMPLE."""

    def __init__(
        self,
        theta_limit: float,
        u_max: float,
        watchdog_ms: int,
        brake_tau: float = BRAKE_TAU,
        rest_rate: float = REST_RATE,
        rest_samples: int = REST_SAMPLES,
        start_us: int = 0,
    ):
        self.theta_limit = theta_limit
        self.u_max = u_max
        self.watchdog_us = int(watchdog_ms) * 1000
        self.brake_tau = brake_tau
        self.rest_rate = rest_rate
        self.rest_samples = rest_samples
        self.state = "idle"
        self.u_cmd = 0.0
        self.last_valid_us = start_us
        self.last_sent: int | None = None
        self.answered: int | None = None  # seq of the last valid command
        self.stop_flags = 0  # ST_WATCHDOG / ST_LIMIT once a stop is latched by the rig
        self.stop_reason: str | None = None
        self._bad = False
        self._rest = 0
        self.missed = 0  # samples whose command had not arrived in time
        self.bad_frames = 0

    def sent(self, seq: int, now_us: int) -> None:
        """A SAMPLE with this seq has just been sent."""
        self.last_sent = seq

    def bad_frame(self) -> None:
        self._bad = True
        self.bad_frames += 1

    def receive(self, cmd: m.Command, now_us: int) -> bool:
        """A decoded COMMAND; True if it was valid (answers the last SAMPLE sent). DISABLE
        is obeyed whenever it comes (switching the drive off is always safe; a host that
        answers late must still be able to end the run)."""
        if cmd.mode == m.MODE_DISABLE and self.last_sent is not None:
            self.state = "disabled"
            return True
        if self.last_sent is None or cmd.seq != self.last_sent or cmd.seq == self.answered:
            self.bad_frame()
            return False
        self.answered = cmd.seq
        self.last_valid_us = now_us
        if cmd.mode == m.MODE_DISABLE:
            self.state = "disabled"
        elif self.state in LATCHED:
            pass  # a latched stop ends only with DISABLE
        elif cmd.mode == m.MODE_RUN:
            self.state = "run"
            self.u_cmd = min(max(cmd.u, -self.u_max), self.u_max)
        elif cmd.mode == m.MODE_HOLD:
            self.state = "hold"
        else:
            self._latch(0, "the host commanded BRAKE")
        return True

    def _latch(self, flag: int, reason: str) -> None:
        self.state = "brake"
        self.stop_flags |= flag
        self.stop_reason = reason
        self._rest = 0

    def control(self, now_us: int, theta: float, w: float, seq: int | None = None):
        """-> (u [rad/s^2] to apply over the next period, status of the next SAMPLE). `seq`:
        the sample about to be sent (to tell whether the command for the one before came)."""
        missed = False
        if seq is not None and self.last_sent is not None and self.answered != self.last_sent:
            missed = self.state not in LATCHED
            self.missed += missed
        if self.state in ("idle", "run", "hold"):
            if now_us - self.last_valid_us > self.watchdog_us:
                self._latch(
                    m.ST_WATCHDOG,
                    f"no valid command for {(now_us - self.last_valid_us) / 1000:.0f} ms "
                    f"(watchdog {self.watchdog_us // 1000} ms)",
                )
            elif abs(theta) > self.theta_limit:
                self._latch(
                    m.ST_LIMIT, f"|theta| = {abs(theta):.3f} rad beyond {self.theta_limit:g} rad"
                )
        status = self.stop_flags
        if self.state == "run":
            u = self.u_cmd
            status |= m.ST_DRIVE_ENABLED | m.ST_RUNNING
        elif self.state in ("idle", "hold"):
            u = self._brake(w)
            status |= m.ST_DRIVE_ENABLED | m.ST_HOLDING
        elif self.state == "brake":
            self._rest = self._rest + 1 if abs(w) < self.rest_rate else 0
            if self._rest >= self.rest_samples:
                self.state = "rest"
                u = 0.0
                status |= m.ST_AT_REST
            else:
                u = self._brake(w)
                status |= m.ST_DRIVE_ENABLED | m.ST_BRAKING
        elif self.state == "rest":
            u = 0.0
            status |= m.ST_AT_REST
        else:
            u = 0.0
            status |= m.ST_DISABLED
        if missed:
            status |= m.ST_MISSED
        if self._bad:
            status |= m.ST_BAD_FRAME
            self._bad = False
        return u, status

    def _brake(self, w: float) -> float:
        return -min(max(w / self.brake_tau, -self.u_max), self.u_max)
