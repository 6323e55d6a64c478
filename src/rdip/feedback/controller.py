"""The controller: plant-agnostic, called every 1 ms with the step index and the measured
encoder angles, returns the arm acceleration command u [rad/s^2].

The same object drives the simulator and, later, a real rig over a serial link: it needs only
`step(k, y)`. Inside (tables from rdip.feedback.schedule):
  estimate   Kalman filter on the error dx = x - x* (angles and rates); the integral of theta
             is the controller's own state (restarted at each phase, where x7* = 0 too)
  law        u = u*(t) - K(t) (x_hat - x*(t)), angle errors wrapped to [-pi, pi) so a 2 pi
             winding (transition 3 ends at alpha = 2 pi) never causes a turn
  delay      with a one-sample computation delay, u computed at step k is applied over
             [k+1, k+2): the estimate is predicted one step with the model before the law
  limits     saturation at the phase's u limit
  safety     the supervisor faults when (1) |theta| is beyond its limit + `theta_margin`, or
             the arm, braked from now, would stop beyond it; (2) a pendulum is more than
             `neighbourhood` rad (wrapped) from where it should be; (3) an encoder reads more
             than `encoder_gate` counts from the filter's one-step prediction on GATE_SAMPLES
             samples running (a glitch, a frozen encoder, a model far off); (4) the theta
             reading stands still while the commands applied would have turned the arm (a
             frozen encoder); (5) the arm's rate does not change as the commands applied say
             (the drive does not deliver). `fault_reason` says why; (1) looks ahead with the supervisor's
             own arm rate; (3) and (4) start once the filter has converged (GATE_WARMUP).
  safe stop  from the fault on the arm is braked to rest (docs/reliability.md#safe-stop):
             u = -clip(w / `brake_tau`, -u_max, u_max), w the arm rate predicted to the sample
             the command applies over and u_max the faulted phase's limit. Modes: 'fault' on
             the sample the fault is found, 'brake' while braking, 'stopped' once |w| <
             `rest_rate` on REST_SAMPLES samples running: u = 0 from then on and
             `drive_enabled` False (a real loop disables the drive there). `fault` records
             when, why, and when the arm came to rest.

The supervisor's arm rate (`ArmMonitor`) does not come from the Kalman filter, which a fault
may corrupt: the arm is an acceleration source (theta_ddot = u), so its rate follows from the
20,000 CPR theta encoder over RATE_WINDOW samples and the commands applied in them, exactly for
a double integrator. When the theta encoder itself is at fault, the rate is the one at the last
sample it was trusted, plus the commands applied since (dead reckoning); after a jump (not a
freeze) the encoder is trusted again once its readings move consistently.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from rdip.core.hardware import ENCODER_CPR, ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.feedback.schedule import NE, Schedule

# The supervisor's encoder check. Measured on the paper's tour (profile rig): the largest
# innovation is 2 counts on every encoder at +-3 % parameter mismatch and 12 counts (beta) at
# +-10 %, where most tours fail anyway; a glitch must exceed the gate on two samples running, so
# one stale sample (the arm moves at most ~30 counts per sample) does not stop a tour.
ENCODER_GATE = 20  # counts, on each encoder
GATE_SAMPLES = 2
# The filter starts from a zero error whatever the rig's state: the estimator-based checks start
# once it has converged (its slowest rate gain, 29 /s on theta, has then cut an initial error
# 20-fold).
GATE_WARMUP = 100  # samples from the first step
# The brake (docs/reliability.md#safe-stop has the measured choice of tau).
BRAKE_TAU = 0.02  # s: the brake's time constant below saturation
REST_RATE = 0.05  # rad/s: |arm rate| below which the arm is at rest (3 counts over the window)
REST_SAMPLES = 20  # samples running below REST_RATE before the drive is disabled
RATE_WINDOW = 20  # samples: the arm-rate finite difference (resolution 0.016 rad/s)
# The theta check looks ahead: it faults when the arm, braked at the phase's u_max after
# STOP_LATENCY at its present acceleration, would stop beyond the limit + margin. The latency:
# the computation delay (1 ms) and the drive's lag (3 ms) before the brake acts, the growth of
# the predicted stop until the next sample's check (2 ms) and 2 ms to spare.
STOP_LATENCY = 0.008  # s
HISTORY = 256  # samples of theta readings and commands kept for the arm-rate estimate
# A frozen theta encoder: its reading unchanged for FROZEN_SAMPLES or more while the arm,
# reckoned from the rate where the reading stopped changing and the commands applied since,
# turns faster than FROZEN_RATE or has turned by more than FROZEN_ANGLE + FROZEN_DRIFT x the
# time since. A healthy reading stays within one count only while the true rate stays below
# ~0.3 rad/s (sqrt(2 a_max q) at 120 rad/s^2); the reckoning is off by the rate error where it
# starts (< 2 counts over RATE_WINDOW: 0.03 rad/s) and the drive's lag times its acceleration
# change (3 ms x 140 rad/s^2 = 0.42 rad/s at most), and drifts by that rate error and the lag
# times the acceleration at the start (3 ms x 30 rad/s^2 = 0.09 rad/s) at most.
FROZEN_SAMPLES = 20
FROZEN_RATE = 1.5  # rad/s
FROZEN_ANGLE = 0.05  # rad
FROZEN_DRIFT = 0.1  # rad/s
# The drive check: over DRIVE_WINDOW samples the encoder's arm rate must change as the commands
# applied say (theta_ddot = u), up to the drive's lag times its acceleration change (3 ms x
# 140 rad/s^2 = 0.42 rad/s at most) and the rate's resolution at both ends (0.03 rad/s).
# Measured on the paper's tour (profile rig): 0.25 rad/s at most at +-3 % mismatch, 0.37 at
# +-10 %.
DRIVE_WINDOW = 50  # samples
DRIVE_GATE = 0.6  # rad/s
# After a theta jump the encoder counts again: trusted again once a window clear of the jump
# shows the arm moving at a rate within RETRUST_RATE of the reckoning.
RETRUST_RATE = 0.5  # rad/s
SAFE_STOP_MODES = ("fault", "brake", "stopped")
ENCODER_NAMES = ("theta", "alpha", "beta")


@dataclass
class FaultRecord:
    """When and why the supervisor stopped, in steps (t = k dt). `brake_start`: the first step
    the brake command is applied over (the fault step + the computation delay); `at_rest`: the
    step the arm was found at rest and the drive disabled (None while braking); `arm_rate`:
    where the brake's arm rate came from ('theta encoder', 'dead reckoning', or one then the
    other); `arm_rate_at_fault` [rad/s]."""

    step: int
    reason: str
    phase: str
    u_max: float
    theta_limit: float
    brake_start: int
    arm_rate: str
    arm_rate_at_fault: float
    at_rest: int | None = None


class ArmMonitor:
    """The supervisor's own view of the arm: the theta readings and the commands applied
    (HISTORY samples), the arm rate from them (`rate`, RATE_WINDOW samples, updated in O(1)
    per sample), how long the reading has stood still (`run`) and, over a long run, the arm
    reckoned from where it stopped changing (`reckoned` = [rate, angle])."""

    def __init__(self, delay_steps: int):
        self.delay_steps = delay_steps
        self.theta: deque[float] = deque(maxlen=HISTORY)  # the reading of steps k-n+1 .. k
        self.u: deque[float] = deque(maxlen=HISTORY)  # the command returned at steps ..k_u
        self.k = -1  # the step of the newest reading
        self.k_u = -1  # the step of the newest command
        self.steps = 0
        self.run = 0  # samples since the reading last changed
        self.reckoned: list[float] | None = None
        self.rate = 0.0
        self._win: deque[float] = deque()  # the accelerations applied in the rate window
        self._rates: deque[float] = deque(maxlen=DRIVE_WINDOW + 1)  # `rate` of the last steps
        self._drive: deque[float] = deque()  # the accelerations applied over DRIVE_WINDOW
        self._drive_sum = 0.0
        self._s0 = 0.0  # their sum
        self._s1 = 0.0  # their sum weighted by (position in the window + 1/2)

    def observe(self, k: int, theta: float) -> None:
        """Step k's theta reading: the history, the rate, the run, the reckoning."""
        a = self.applied(k - 1)
        th = self.theta
        if th:
            if theta == th[-1]:
                self.run += 1
            else:
                self.run = 0
                self.reckoned = None
            # The windows gain the interval [k-1, k); the rate window, full, slides: every
            # weight drops by one.
            win = self._win
            if len(win) == RATE_WINDOW:
                old = win.popleft()
                self._s1 += 0.5 * old - self._s0
                self._s0 -= old
            win.append(a)
            self._s1 += a * (len(win) - 0.5)
            self._s0 += a
            drive = self._drive
            if len(drive) == DRIVE_WINDOW:
                self._drive_sum -= drive.popleft()
            drive.append(a)
            self._drive_sum += a
            m = len(win)
            th.append(theta)
            self.rate = (theta - th[-1 - m] + _DT2 * self._s1) / (m * SAMPLE_PERIOD)
        else:
            th.append(theta)
            self.rate = 0.0
        self.k = k
        self.steps += 1
        self._rates.append(self.rate)
        if self.run >= FROZEN_SAMPLES:
            dt = SAMPLE_PERIOD
            if self.reckoned is None:
                self.reckoned = list(self.reckon(k - self.run, k))
            else:
                r = self.reckoned
                r[1] += r[0] * dt + 0.5 * a * dt * dt
                r[0] += a * dt

    def rate_change(self) -> tuple[float, float]:
        """(measured, commanded) change of the arm rate over the last DRIVE_WINDOW samples
        [rad/s]: the encoder's rate now minus then, and the sum of the accelerations applied."""
        return self._rates[-1] - self._rates[0], self._drive_sum * SAMPLE_PERIOD

    def command(self, k: int, u: float) -> None:
        self.u.append(u)
        self.k_u = k

    def applied(self, j: int) -> float:
        """The command applied over [j, j + 1) (returned at j - delay); 0 before the history."""
        i = len(self.u) - 1 - (self.k_u - (j - self.delay_steps))
        return self.u[i] if 0 <= i < len(self.u) else 0.0

    def index(self, s: int) -> int:
        """Position of step s's reading in the history (< 0: before it)."""
        return len(self.theta) - 1 - (self.k - s)

    def encoder_rate(self, end: int) -> float:
        """The arm rate at step `end` from the readings over the RATE_WINDOW samples up to it
        and the accelerations a_j applied in between: w_e = (theta_e - theta_{e-m} + dt^2
        sum_j a_j (j - e + m + 1/2)) / (m dt), j = e-m .. e-1, m = RATE_WINDOW (fewer at the
        start); exact for theta_ddot = a_j constant over each sample. `rate` is this at k."""
        ie = self.index(end)
        m = min(RATE_WINDOW, ie)
        if m <= 0:
            return 0.0
        th, dt = self.theta, SAMPLE_PERIOD
        acc = sum(self.applied(j) * (j - end + m + 0.5) for j in range(end - m, end))
        return (th[ie] - th[ie - m] + dt * dt * acc) / (m * dt)

    def reckon(self, start: int, k: int) -> tuple[float, float]:
        """(rate, angle) of the arm at step k from the encoder at step `start` and the commands
        applied from `start` to k (theta_ddot = u)."""
        w = self.encoder_rate(start)
        theta = self.theta[max(self.index(start), 0)]
        dt = SAMPLE_PERIOD
        for j in range(start, k):
            a = self.applied(j)
            theta += w * dt + 0.5 * a * dt * dt
            w += a * dt
        return w, theta

    def last_moving(self, before: int) -> int:
        """The step of the first reading of the run of identical readings that ends at step
        `before` (a frozen encoder repeats the last true reading)."""
        th = self.theta
        i = max(self.index(before), 0)
        while i > 0 and th[i - 1] == th[i]:
            i -= 1
        return self.k - (len(th) - 1 - i)


class TransitionController:
    """Runs the schedule: hold, transition, hold, ... (docs/feedback.md); on a fault, brakes the
    arm to rest (docs/reliability.md)."""

    def __init__(
        self,
        schedule: Schedule,
        delay_steps: int = 1,
        theta_margin: float = 0.5,
        neighbourhood: float = 1.0,
        encoder_gate: float | None = ENCODER_GATE,
        brake_tau: float = BRAKE_TAU,
        rest_rate: float = REST_RATE,
    ):
        if delay_steps not in (0, 1):
            raise ValueError(f"delay_steps: expected 0 or 1, got {delay_steps}")
        if not brake_tau > 0:
            raise ValueError(f"brake_tau: expected a time constant > 0 s, got {brake_tau}")
        if not rest_rate > 0:
            raise ValueError(f"rest_rate: expected a rate > 0 rad/s, got {rest_rate}")
        self.schedule = schedule
        self.delay_steps = delay_steps
        self.theta_margin = theta_margin
        self.neighbourhood = neighbourhood
        # None: no encoder checks (a replay that injects glitches on purpose).
        self.encoder_gate = encoder_gate
        self._gate = (
            None
            if encoder_gate is None
            else tuple(float(encoder_gate * q) for q in ENCODER_RESOLUTION)
        )
        self.brake_tau = brake_tau
        self.rest_rate = rest_rate
        self.reset()

    def reset(self) -> None:
        self._dx_pred = np.zeros(NE)
        self._full = np.zeros(NX)
        self._dx7 = 0.0
        self._u_next = 0.0
        self._phase = None
        self.mode = "hold"
        self.fault_reason: str | None = None
        self.fault: FaultRecord | None = None
        self.drive_enabled = True
        self.x_est = np.zeros(NX)
        self.x_ref = np.zeros(NX)
        self.phase_label = ""
        self.arm = ArmMonitor(self.delay_steps)
        self._over = [0, 0, 0]  # samples running over the encoder gate, per encoder
        self._first_over = [0, 0, 0]
        # The brake's arm estimate: from the encoder, or reckoned (`_reckoning`).
        self._w = 0.0
        self._theta = 0.0
        self._reckoning = False
        self._retrust_from: int | None = None
        self._sources: list[str] = []
        self._rest = 0

    @property
    def arm_rate(self) -> float:
        """The supervisor's arm rate [rad/s] at the last step: the encoder's before a fault,
        the brake's estimate after."""
        return self._w if self.fault is not None else self.arm.rate

    def step(self, k: int, y: np.ndarray) -> float:
        """Measured angles y = (theta, alpha, beta) [rad] at step k -> u [rad/s^2]."""
        self.arm.observe(k, float(y[0]))
        if self.fault is not None:
            u = self._brake_step(k, y)
        else:
            u = self._track(k, y)
        self.arm.command(k, u)
        return u

    def _track(self, k: int, y: np.ndarray) -> float:
        ph, j = self.schedule.at(k)
        x_ref, u_ref = ph.ref(j)
        if ph is not self._phase:
            self._phase = ph
            self._dx7 = 0.0
            self.mode, self.phase_label = ph.kind, ph.label
        K, Ad, Bd, L = ph.gains(j)
        pred = self._dx_pred
        d0 = y[0] - x_ref[0]
        d1 = (y[1] - x_ref[1] + _PI) % _TWO_PI - _PI
        d2 = (y[2] - x_ref[2] + _PI) % _TWO_PI - _PI
        i0, i1, i2 = d0 - pred[0], d1 - pred[1], d2 - pred[2]
        innov = np.array((i0, i1, i2))
        full = self._full
        full[:NE] = pred + L @ innov
        full[NE] = self._dx7
        self.x_ref = x_ref
        self.x_est = x_ref + full
        why = self._supervise(k, y, ph, d1, d2, (float(i0), float(i1), float(i2)))
        if why is not None:
            return self._fault(k, ph, *why)
        if self.delay_steps == 0:
            u = _clip(u_ref - float(K @ full), ph.u_max)
            nxt = Ad @ full + Bd * (u - u_ref)
        else:
            nxt = Ad @ full + Bd * (self._u_next - u_ref)  # what is applied over [k, k+1)
            phn, jn = self.schedule.at(k + 1)
            if phn is not ph:
                nxt[NE] = 0.0  # the next phase restarts the integral
            un_ref = phn.u_ref[min(jn, phn.u_ref.shape[0] - 1)]
            Kn = phn.K[jn if phn.K.shape[0] > 1 else 0]
            u = _clip(un_ref - float(Kn @ nxt), phn.u_max)
            self._u_next = u
        self._dx_pred = nxt[:NE]
        self._dx7 = nxt[NE]
        return u

    # ---- the supervisor -----------------------------------------------------------------------

    def _supervise(self, k, y, ph, d1, d2, innov):
        """None, or (reason, step since which the theta encoder is at fault or None, frozen)."""
        lim = ph.theta_max + self.theta_margin
        warm = self.arm.steps > GATE_WARMUP
        if abs(y[0]) > lim:
            return (
                f"{ph.label}: |theta| = {abs(y[0]):.3f} rad exceeds the limit "
                f"{ph.theta_max:g} rad + margin {self.theta_margin:g} rad",
                k if self._implausible(innov) else None,
                False,
            )
        arm = self.arm
        w = arm.rate
        a_now = arm.applied(k if self.delay_steps else k - 1)  # what the arm does meanwhile
        stop = y[0] + brake_distance(w, ph.u_max, self.brake_tau, accel=a_now)
        if abs(stop) > lim:
            return (
                f"{ph.label}: the arm (theta = {y[0]:.3f} rad at {w:.2f} rad/s) could not be "
                f"braked at {ph.u_max:g} rad/s^2 before |theta| = {abs(stop):.3f} rad, beyond "
                f"the limit {ph.theta_max:g} rad + margin {self.theta_margin:g} rad",
                k if self._implausible(innov) else None,
                False,
            )
        if abs(d1) > self.neighbourhood or abs(d2) > self.neighbourhood:
            which, far = (
                ("pendulum 1 (alpha)", abs(d1))
                if abs(d1) >= abs(d2)
                else ("pendulum 2 (beta)", abs(d2))
            )
            return (
                f"{ph.label}: {which} is {far:.2f} rad from its reference "
                f"(> {self.neighbourhood:g} rad)",
                k if self._implausible(innov) else None,
                False,
            )
        if self._gate is None or not warm:
            return None
        bad = self._encoder_check(k, innov)
        if bad is not None:
            i, since = bad
            return (
                f"{ph.label}: the {ENCODER_NAMES[i]} encoder reads "
                f"{abs(innov[i]) / ENCODER_RESOLUTION[i]:.0f} counts from the estimator's "
                f"prediction on {k - since + 1} samples running (gate {self.encoder_gate:g} "
                f"counts of {ENCODER_CPR[i]} CPR): an encoder fault or a model far off",
                since if i == 0 else None,
                False,
            )
        if arm.run >= FROZEN_SAMPLES:
            w, theta = arm.reckoned
            moved = abs(theta - y[0])
            if (
                abs(w) > FROZEN_RATE
                or moved > FROZEN_ANGLE + FROZEN_DRIFT * arm.run * SAMPLE_PERIOD
            ):
                return (
                    f"{ph.label}: the theta encoder reading has not changed for {arm.run} "
                    "samples while the commands applied since would have turned the arm by "
                    f"{theta - y[0]:+.3f} rad, to {w:+.2f} rad/s: a frozen encoder",
                    k - arm.run,
                    True,
                )
        if arm.steps > DRIVE_WINDOW + RATE_WINDOW and self._over[0] == 0:
            got, asked = arm.rate_change()
            if abs(got - asked) > DRIVE_GATE:
                return (
                    f"{ph.label}: over {DRIVE_WINDOW} ms the arm's rate changed by {got:+.2f} "
                    f"rad/s where the commands asked for {asked:+.2f} rad/s: the drive does not "
                    "deliver (saturated, weak or failing)",
                    None,
                    False,
                )
        return None

    def _implausible(self, innov) -> bool:
        """Is this theta reading itself a glitch (far from the filter's prediction)?"""
        return (
            self._gate is not None
            and self.arm.steps > GATE_WARMUP
            and abs(innov[0]) > self._gate[0]
        )

    def _encoder_check(self, k: int, innov: tuple) -> tuple[int, int] | None:
        """(encoder, first step over the gate) once an encoder has been over the gate on
        GATE_SAMPLES samples running, else None."""
        gate, over = self._gate, self._over
        for i in range(3):
            if abs(innov[i]) > gate[i]:
                if over[i] == 0:
                    self._first_over[i] = k
                over[i] += 1
                if over[i] >= GATE_SAMPLES:
                    return i, self._first_over[i]
            else:
                over[i] = 0
        return None

    # ---- the safe stop ------------------------------------------------------------------------

    def _fault(self, k: int, ph, why: str, theta_bad_since: int | None, frozen: bool) -> float:
        """Stop tracking at step k: record why, pick the arm estimate, start braking. With the
        theta encoder at fault since `theta_bad_since`, the arm is reckoned from the last
        reading before it (the first of a run of identical readings ending there)."""
        self.mode = "fault"
        self.fault_reason = why
        arm = self.arm
        if theta_bad_since is None:
            self._w, self._theta = arm.rate, arm.theta[-1]
            self._sources = ["theta encoder"]
        else:
            if frozen and arm.reckoned is not None:
                self._w, self._theta = arm.reckoned
            else:
                self._w, self._theta = arm.reckon(arm.last_moving(theta_bad_since - 1), k)
            self._distrust(None if frozen else theta_bad_since)
        self.fault = FaultRecord(
            step=k,
            reason=why,
            phase=ph.label,
            u_max=ph.u_max,
            theta_limit=ph.theta_max + self.theta_margin,
            brake_start=k + self.delay_steps,
            arm_rate=", then ".join(self._sources),
            arm_rate_at_fault=self._w,
        )
        return self._brake_command(k)

    def _distrust(self, retrust_after: int | None) -> None:
        """Reckon the arm from now on; trust the encoder again (not after a freeze: None) once
        a rate window clear of `retrust_after` agrees."""
        self._reckoning = True
        self._retrust_from = None if retrust_after is None else retrust_after + RATE_WINDOW
        self._sources.append("dead reckoning")

    def _brake_step(self, k: int, y: np.ndarray) -> float:
        if self.mode == "stopped":
            return 0.0
        self.mode = "brake"
        arm, dt = self.arm, SAMPLE_PERIOD
        a = arm.applied(k - 1)
        w_pred = self._w + a * dt
        th_pred = self._theta + self._w * dt + 0.5 * a * dt * dt
        if self._reckoning:
            self._w, self._theta = w_pred, th_pred
            if (
                self._retrust_from is not None
                and k >= self._retrust_from
                and arm.run < RATE_WINDOW
                and abs(arm.rate - w_pred) < RETRUST_RATE
            ):
                self._reckoning = False
                self._sources.append("theta encoder again")
        elif self._gate is not None and abs(y[0] - th_pred) > self._gate[0]:
            # The reading left the arm's own kinematics: a glitch after the fault.
            self._w, self._theta = w_pred, th_pred
            self._distrust(k)
        if not self._reckoning:
            self._w, self._theta = arm.rate, float(y[0])
        self.fault.arm_rate = ", then ".join(self._sources)
        return self._brake_command(k)

    def _brake_command(self, k: int) -> float:
        """u = -clip(w / tau, -u_max, u_max), w predicted to the step the command applies at;
        once the arm has been at rest on REST_SAMPLES samples running: stopped, u = 0."""
        f = self.fault
        self.x_est = self.x_est.copy()
        self.x_est[0], self.x_est[3] = self._theta, self._w
        self._rest = self._rest + 1 if abs(self._w) < self.rest_rate else 0
        if self._rest >= REST_SAMPLES:
            self.mode = "stopped"
            self.drive_enabled = False
            f.at_rest = k
            return 0.0
        w = self._w + self.arm.applied(k) * SAMPLE_PERIOD if self.delay_steps else self._w
        return _clip(-w / self.brake_tau, f.u_max)


def brake_distance(
    w: float, u_max: float, tau: float, latency: float = STOP_LATENCY, accel: float = 0.0
) -> float:
    """How far [rad, signed] the arm turning at w [rad/s] and accelerating at `accel` [rad/s^2]
    goes before the brake has it at rest: `latency` [s] at that acceleration, then u =
    -clip(w / tau, -u_max, u_max) on theta_ddot = u: at u_max down to u_max tau and
    exponentially from there, w^2 / (2 u_max) + u_max tau^2 / 2, or |w| tau when
    |w| <= u_max tau."""
    w_b = w + accel * latency
    a = abs(w_b)
    knee = u_max * tau
    d = a * tau if a <= knee else a * a / (2 * u_max) + knee * tau / 2
    return w * latency + 0.5 * accel * latency * latency + (d if w_b >= 0 else -d)


def brake_time(w: float, u_max: float, tau: float, rest_rate: float = REST_RATE) -> float:
    """How long [s] the brake takes from w [rad/s] to |w| < rest_rate (no latency): at u_max
    to u_max tau, then tau ln(u_max tau / rest_rate)."""
    a = abs(w)
    if a < rest_rate:
        return 0.0
    knee = u_max * tau
    if a <= knee:
        return tau * float(np.log(a / rest_rate))
    return (a - knee) / u_max + tau * float(np.log(knee / rest_rate))


_PI = np.pi
_TWO_PI = 2 * np.pi
_DT2 = SAMPLE_PERIOD * SAMPLE_PERIOD


def _clip(u: float, limit: float) -> float:
    return -limit if u < -limit else (limit if u > limit else u)
