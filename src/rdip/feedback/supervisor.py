"""The safety supervisor's parts (docs/reference/reliability.md): the fault rules' constants, the fault
record, the supervisor's own view of the arm (`ArmMonitor`) and the brake law's distance and
time. `rdip.feedback.controller.TransitionController` applies the rules and brakes.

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

from rdip.core.hardware import SAMPLE_PERIOD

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
# The brake (docs/reference/reliability.md#safe-stop has the measured choice of tau).
BRAKE_TAU = 0.02  # s: the brake's time constant below saturation
REST_RATE = 0.05  # rad/s: |arm rate| below which the arm is at rest (3 counts over the window)
REST_SAMPLES = 20  # samples running below REST_RATE before the drive is disabled
RATE_WINDOW = 20  # samples: the arm-rate finite difference (resolution 0.016 rad/s)
# The theta check looks ahead: it faults when the arm, braked at the phase's u_max after
# STOP_LATENCY at its present acceleration, would stop beyond the limit + margin. The latency:
# the computation delay (1 ms) and the drive's lag (3 ms) before the brake acts, the growth of
# the predicted stop until the next sample's check (2 ms) and 2 ms to spare.
STOP_LATENCY = 0.008  # s
HISTORY = 256  # samples of theta readings and commands kept (the drive check reads 70 back)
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
# ... for some latency L of 0 .. DRIVE_LATENCY samples: the latency a drive and its bus may add
# beyond the modelled computation delay (1 ms) and lag (3 ms), unknown to the controller. Under
# latency L the arm turns at the commands applied L samples late, so the check compares the
# rate change the encoder shows under that hypothesis (the rate's in-window acceleration term
# shifted by L too) with the sum of those commands; a drive that delivers with some latency
# within the bound passes, one that delivers less than asked (weak, saturated) or more (a push,
# a wrong gain) fails at every L. The braking look-ahead still counts on STOP_LATENCY.
DRIVE_LATENCY = 20  # samples (20 ms)
# Noise-aware gates, as a constant-false-alarm-rate detector sets them: each encoder's gate
# grows with the noise its innovations show, gate^2 = ENCODER_GATE^2 + (ENCODER_SIGMAS rms)^2,
# and the drive gate with the noise the theta encoder puts on the measured rate change,
# DRIVE_GATE^2 + (DRIVE_SIGMAS RATE_NOISE_GAIN rms_theta)^2 (the fixed parts bound the model's
# own errors, the noise adds to them: in quadrature, independent). rms: the running RMS of the
# encoder's innovation (the filter's one-step prediction error), a plain mean over the first
# NOISE_SAMPLES samples from the first step (the gates open at GATE_WARMUP on a 100-sample
# estimate), then exponentially weighted with a time constant of NOISE_SAMPLES samples; a
# sample beyond its gate is left out (a suspect, not noise: a fault's own innovations, or the
# filter's start-up transient, do not widen the gate that is to find them), and the RMS is
# capped at NOISE_MAX counts: a slow rise of the noise cannot widen the gates
# beyond sqrt(20^2 + (5 x 15)^2) = 78 counts (a 200-count jump reads 149 counts on its second
# sample, docs/reference/reliability.md) and 2.9 rad/s; an encoder noisier than that faults on its noise.
# Measured at 10 counts of Gaussian noise on theta (rdip robustness, noise axis): innovation
# RMS 10-12 counts, the samples nearly uncorrelated (lag-1 correlation -0.1 .. 0.1).
# ENCODER_SIGMAS: two samples running beyond 5 sigma, P(|z| > 5) = 5.7e-7 each, is 3e-13 for
# independent samples, 6e-8 per 65 s tour of 65,000 samples x 3 encoders (the bound for a
# single sample, 0.11 per tour, is what GATE_SAMPLES buys down). DRIVE_SIGMAS: the rate change
# (theta_k - theta_k-M - theta_k-W + theta_k-W-M) / (M dt) + ... has the noise std
# 2 sigma / (M dt) = RATE_NOISE_GAIN sigma, and every sample's test sees four new readings (one
# test per sample, no two-running rule): P(|z| > 6) = 2.0e-9, 1.3e-4 per tour.
NOISE_SAMPLES = 500  # samples (0.5 s)
NOISE_MAX = 15  # counts RMS, on each encoder
ENCODER_SIGMAS = 5.0
DRIVE_SIGMAS = 6.0
RATE_NOISE_GAIN = 2 / (RATE_WINDOW * SAMPLE_PERIOD)  # [1/s] rate-change std per rad of noise
# After a theta jump the encoder counts again: trusted again once a window clear of the jump
# shows the arm moving at a rate within RETRUST_RATE of the reckoning.
RETRUST_RATE = 0.5  # rad/s
SAFE_STOP_MODES = ("fault", "brake", "stopped")
ENCODER_NAMES = ("theta", "alpha", "beta")

_DT2 = SAMPLE_PERIOD * SAMPLE_PERIOD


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
        self._s0 = 0.0  # their sum
        self._s1 = 0.0  # their sum weighted by (position in the window + 1/2)
        self._drive: deque[float] = deque()  # the accelerations applied over DRIVE_WINDOW
        self._drive_sum = 0.0
        # `_s1` and `_drive_sum` of the last steps: the drive check's latency hypotheses read
        # them L steps back (the windows of the commands L samples late).
        self._s1s: deque[float] = deque(maxlen=DRIVE_WINDOW + DRIVE_LATENCY + 1)
        self._sums: deque[float] = deque(maxlen=DRIVE_LATENCY + 1)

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
        self._s1s.append(self._s1)
        self._sums.append(self._drive_sum)
        if self.run >= FROZEN_SAMPLES:
            dt = SAMPLE_PERIOD
            if self.reckoned is None:
                self.reckoned = list(self.reckon(k - self.run, k))
            else:
                r = self.reckoned
                r[1] += r[0] * dt + 0.5 * a * dt * dt
                r[0] += a * dt

    @property
    def drive_ready(self) -> bool:
        """Has the history every window the drive check reads (full rate windows back to
        DRIVE_WINDOW + DRIVE_LATENCY samples ago)?"""
        return self.steps > DRIVE_WINDOW + RATE_WINDOW + DRIVE_LATENCY

    def rate_change(self, latency: int = 0) -> tuple[float, float]:
        """(measured, commanded) change of the arm rate over the last DRIVE_WINDOW samples
        [rad/s] if the drive applies every command `latency` samples late: the encoder's rate
        now minus then, each with the in-window accelerations of that hypothesis (the rate
        window's sums of `latency` steps earlier), and the sum of the accelerations it applied.
        At latency 0 the first is `rate` now minus `rate` DRIVE_WINDOW steps ago. Needs
        `drive_ready`."""
        th, s1, m = self.theta, self._s1s, RATE_WINDOW
        w, md = DRIVE_WINDOW, RATE_WINDOW * SAMPLE_PERIOD
        now = (th[-1] - th[-1 - m] + _DT2 * s1[-1 - latency]) / md
        then = (th[-1 - w] - th[-1 - w - m] + _DT2 * s1[-1 - w - latency]) / md
        return now - then, self._sums[-1 - latency] * SAMPLE_PERIOD

    def drive_mismatch(self, gate2: float) -> tuple[float, float, int] | None:
        """None when, for some latency L in 0 .. DRIVE_LATENCY, the measured rate change is
        within sqrt(gate2) [rad/s] of the commanded one (`rate_change(L)`; L = 0 first, so a
        drive on time costs one evaluation); else (measured, commanded, L) of the closest L.
        O(DRIVE_LATENCY) at most."""
        best = None
        for lat in range(DRIVE_LATENCY + 1):
            got, asked = self.rate_change(lat)
            d = got - asked
            e = d * d
            if e <= gate2:
                return None
            if best is None or e < best[0]:
                best = (e, got, asked, lat)
        return best[1], best[2], best[3]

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
        # A plain left-to-right sum (Python >= 3.12's sum() compensates; the compiled loop
        # and the C controller add in this order).
        acc = 0.0
        for j in range(end - m, end):
            acc += self.applied(j) * (j - end + m + 0.5)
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


def drive_sentence(label: str, got: float, asked: float, latency: int, gate2: float) -> str:
    """The drive fault's reason: the measured and the asked rate change at the best-matching
    latency, the latencies searched and the gate (squared: gate2 [(rad/s)^2])."""
    return (
        f"{label}: over {DRIVE_WINDOW} ms the arm's rate changed by {got:+.2f} rad/s where the "
        f"commands asked for {asked:+.2f} rad/s (the closest of the drive latencies 0-"
        f"{DRIVE_LATENCY} ms searched: {latency} ms; gate {float(np.sqrt(gate2)):.2f} rad/s): "
        "the drive does not deliver (saturated, weak or failing)"
    )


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
