"""The controller: plant-agnostic, called every 1 ms with the step index and the measured
encoder angles, returns the arm acceleration command u [rad/s^2].

The same object drives the simulator and, later, a real rig over a serial link: it needs only
`step(k, y)`. Inside (tables from rdip.feedback.schedule):
  estimate   Kalman filter on the error dx = x - x* (angles and rates); the integral of theta
             is the controller's own state (restarted at each phase, where x7* = 0 too)
  law        u = u*(t) - K(t) (x_hat - x*(t)), angle errors wrapped to [-pi, pi) so a 2 pi
             winding (transition 3 ends at alpha = 2 pi) never causes a turn
  delay      with a one-sample computation delay, u computed at step k is applied over
             [k+1, k+2): the estimate is predicted one step with the model before the law;
             with a latency estimate (the schedule's `latency_max` > 0,
             rdip.feedback.latency), over 1 + L steps for the L samples of latency the arm's
             response shows, and the law is that of the step the command will act on
  limits     saturation at the phase's u limit
  safety     the supervisor faults when (1) |theta| is beyond its limit + `theta_margin`, or
             the arm, braked from now, would stop beyond it; (2) a pendulum is more than
             `neighbourhood` rad (wrapped) from where it should be; (3) an encoder reads more
             than its gate from the filter's one-step prediction on GATE_SAMPLES samples
             running (a glitch, a frozen encoder, a model far off): `encoder_gate` counts,
             widened with the noise the encoder's innovations show; (4) the theta reading
             stands still while the commands applied would have turned the arm (a frozen
             encoder); (5) the arm's rate does not change as the commands applied say, for any
             drive latency up to DRIVE_LATENCY (the drive does not deliver), within a gate
             widened with the theta encoder's noise. `fault_reason` says why; (1) looks ahead
             with the supervisor's own arm rate; (3)-(5) start once the filter has converged
             (GATE_WARMUP).
  safe stop  from the fault on the arm is braked to rest (rdip.feedback.safe_stop; its law:
             u = -clip(w / `brake_tau`, -u_max, u_max)). Modes: 'fault' on the sample the
             fault is found, 'brake' while braking, 'stopped' once the arm is at rest: u = 0
             from then on and `drive_enabled` False (a real loop disables the drive there).
             `fault` records when, why, and when the arm came to rest.

The supervisor's constants, its fault record, its own view of the arm (`ArmMonitor`) and the
brake's distance and time live in rdip.feedback.supervisor; the brake in rdip.feedback.safe_stop.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from rdip.core.hardware import ENCODER_CPR, ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.feedback.estimator import NE
from rdip.feedback.friction import friction_command, friction_update
from rdip.feedback.latency import LatencyEstimate
from rdip.feedback.safe_stop import Brake
from rdip.feedback.schedule import Schedule
from rdip.feedback.supervisor import (
    BRAKE_TAU,
    DRIVE_GATE,
    DRIVE_SIGMAS,
    ENCODER_GATE,
    ENCODER_NAMES,
    ENCODER_SIGMAS,
    FROZEN_ANGLE,
    FROZEN_DRIFT,
    FROZEN_RATE,
    FROZEN_SAMPLES,
    GATE_SAMPLES,
    GATE_WARMUP,
    NOISE_MAX,
    NOISE_SAMPLES,
    RATE_NOISE_GAIN,
    REST_RATE,
    ArmMonitor,
    FaultRecord,
    brake_distance,
    drive_sentence,
)


class TransitionController:
    """Runs the schedule: hold, transition, hold, ... (docs/reference/feedback.md); on a fault, brakes the
    arm to rest (docs/reference/reliability.md)."""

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
        # The latency estimate extends the one-sample delay's prediction; without that delay
        # (an ideal loop) the controller runs without it, as the C controller does.
        self.latency_max = int(getattr(schedule, "latency_max", 0)) if delay_steps == 1 else 0
        self.latency_offset = int(getattr(schedule, "latency_offset", 0))
        self.theta_margin = theta_margin
        self.neighbourhood = neighbourhood
        # None: no encoder checks (a replay that injects glitches on purpose).
        self.encoder_gate = encoder_gate
        # The gates' fixed parts [rad], and the innovations' mean square cap [rad^2] (squared:
        # the gates are compared squared, as the C controller does without libm).
        self._gate = (
            None
            if encoder_gate is None
            else tuple(float(encoder_gate * q) for q in ENCODER_RESOLUTION)
        )
        cap = [float(NOISE_MAX * q) for q in ENCODER_RESOLUTION]
        self._ms_max = tuple(c * c for c in cap)
        self.brake_tau = brake_tau
        self.rest_rate = rest_rate
        self.reset()

    def reset(self) -> None:
        self._dx_pred = np.zeros(NE)
        self._full = np.zeros(NX)
        self._dx7 = 0.0
        self._c = None  # the parameter directions' estimate (adaptive transitions)
        self.friction = 0.0  # joint 2's Coulomb friction [N m] as the holds estimate it
        n = self.latency_max
        self._latency = LatencyEstimate(n) if n else None
        self._sent = deque([0.0] * (n + 1), maxlen=n + 1)  # the commands of steps k-n-1 .. k-1
        self.latency_estimate = 0  # samples of latency beyond the known delay the arm shows
        self.latency = 0  # ... and those the prediction covers (less the drive lag's)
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
        # The innovations' running mean squares [rad^2] over `_n` samples each, and the squared
        # gates from them (`_set_gates`): the encoders' [rad^2] and the drive's [(rad/s)^2].
        self._ms = [0.0, 0.0, 0.0]
        self._n = [0, 0, 0]
        self._g2 = [0.0, 0.0, 0.0]
        self._drive_g2 = 0.0
        self.brake = Brake(self.delay_steps, self.brake_tau, self.rest_rate)

    @property
    def arm_rate(self) -> float:
        """The supervisor's arm rate [rad/s] at the last step: the encoder's before a fault,
        the brake's estimate after."""
        return self.brake.w if self.fault is not None else self.arm.rate

    def step(self, k: int, y: np.ndarray) -> float:
        """Measured angles y = (theta, alpha, beta) [rad] at step k -> u [rad/s^2]."""
        if self._gate is not None:
            self._set_gates()
        self.arm.observe(k, float(y[0]))
        if self.fault is not None:
            u = self._brake_step(k, y)
        else:
            u = self._track(k, y)
        self.arm.command(k, u)
        return u

    def stop(self, k: int, reason: str) -> None:
        """A fault found outside the controller (the link to the rig, an operator) at step k:
        record it like the supervisor's own and brake from the next step on. No-op after a
        fault."""
        if self.fault is not None:
            return
        ph, _ = self.schedule.at(k)
        if not self.arm.theta:  # nothing measured yet: the arm is where it started, at rest
            self.arm.observe(k, float(ph.ref(0)[0][0]))
        self._fault(k, ph, reason, None, False)

    def _track(self, k: int, y: np.ndarray) -> float:
        ph, j = self.schedule.at(k)
        x_ref, u_ref = ph.ref(j)
        ad = ph.adaptive
        if ph is not self._phase:
            self._phase = ph
            self._dx7 = 0.0
            self.mode, self.phase_label = ph.kind, ph.label
            # The parameter errors' estimate starts from its prior (zero) in each transition;
            # holds leave it alone.
            if ad is not None:
                self._c = np.zeros(ad.n_dir)
        _, Ad, Bd, L = ph.gains(j)
        pred = self._dx_pred
        d0 = y[0] - x_ref[0]
        d1 = (y[1] - x_ref[1] + _PI) % _TWO_PI - _PI
        d2 = (y[2] - x_ref[2] + _PI) % _TWO_PI - _PI
        i0, i1, i2 = d0 - pred[0], d1 - pred[1], d2 - pred[2]
        innov = np.array((i0, i1, i2))
        full = self._full
        corr = L @ innov
        full[:NE] = pred + corr
        full[NE] = self._dx7
        self.x_ref = x_ref
        self.x_est = x_ref + full
        innov3 = (float(i0), float(i1), float(i2))
        why = self._supervise(k, y, ph, d1, d2, innov3)
        if why is not None:
            return self._fault(k, ph, *why)
        if self._gate is not None:
            self._learn_noise(innov3)
        c = None
        if ad is not None:
            c = ad.project(self._c + ad.L_c[j] @ innov)
            self._c = c
        if ph.friction is not None:
            self.friction = friction_update(
                self.friction, ph.friction, float(corr[4]), float(corr[5]), float(self.x_est[5])
            )
        if self.delay_steps:
            return self._track_ahead(k, ph, j, full, u_ref, Ad, Bd, ad, c)
        u = self._law(ph, j, full, c)
        nxt = Ad @ full + Bd * (u - u_ref)
        if c is not None:
            nxt += ad.G[j] @ c  # the parameter errors' share of the next error
        self._dx_pred = nxt[:NE]
        self._dx7 = nxt[NE]
        return u

    def _track_ahead(self, k, ph, j, full, u_ref, Ad, Bd, ad, c) -> float:
        """The law with the computation delay and L samples of latency beyond it (0 without a
        latency estimate): the command of step k - 1 - L is applied over [k, k+1); the estimate
        is predicted to k + 1 + L under the commands in flight (a phase change on the way
        restarts the integral), and u is the law of that step, where it will act."""
        if self._latency is not None:
            self.latency_estimate = self._latency.update(self.arm)
            self.latency = max(self.latency_estimate - self.latency_offset, 0)
        lat = self.latency
        sent = self._sent
        first = len(sent) - 1 - lat  # sent[first + i]: the command applied over [k+i, k+i+1)
        nxt = Ad @ full + Bd * (sent[first] - u_ref)
        if c is not None:
            nxt += ad.G[j] @ c
        pc, jc = self.schedule.at(k + 1)
        if pc is not ph:
            nxt[NE] = 0.0
        self._dx_pred = nxt[:NE]
        self._dx7 = nxt[NE]
        z = nxt
        for i in range(1, lat + 1):
            _, Ai, Bi, _ = pc.gains(jc)
            z = Ai @ z + Bi * (sent[first + i] - pc.u_ref[min(jc, pc.u_ref.shape[0] - 1)])
            if c is not None and pc is ph:
                z += ad.G[jc] @ c
            pn, jn = self.schedule.at(k + 1 + i)
            if pn is not pc:
                z[NE] = 0.0
            pc, jc = pn, jn
        u = self._law(pc, jc, z, c if pc is ph else None)
        sent.append(u)
        return u

    def _law(self, ph, j: int, z: np.ndarray, c: np.ndarray | None) -> float:
        """u of local step j of phase `ph` [rad/s^2] from the error estimate z (7,) there: the
        feedforward, the LQ gain on z, with adaptive tracking the gain on the parameter
        estimate c (None: none), with a hold's friction estimate its compensation, clipped."""
        u_fb = ph.u_ref[min(j, ph.u_ref.shape[0] - 1)] - float(
            ph.K[j if ph.K.shape[0] > 1 else 0] @ z
        )
        if c is not None:
            u_fb -= float(ph.adaptive.K_c[j] @ c)
        if ph.friction is not None:
            u_fb += friction_command(self.friction, ph.friction, float(self.x_est[5]))
        return _clip(u_fb, ph.u_max)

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
            q = ENCODER_RESOLUTION[i]
            gate = float(np.sqrt(self._g2[i] / (q * q)))
            return (
                f"{ph.label}: the {ENCODER_NAMES[i]} encoder reads "
                f"{abs(innov[i]) / q:.0f} counts from the estimator's "
                f"prediction on {k - since + 1} samples running (gate {gate:.0f} "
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
        if arm.drive_ready and self._over[0] == 0:
            bad = arm.drive_mismatch(self._drive_g2)
            if bad is not None:
                return (drive_sentence(ph.label, *bad, self._drive_g2), None, False)
        return None

    def _implausible(self, innov) -> bool:
        """Is this theta reading itself a glitch (far from the filter's prediction)?"""
        return (
            self._gate is not None
            and self.arm.steps > GATE_WARMUP
            and innov[0] * innov[0] > self._g2[0]
        )

    def _encoder_check(self, k: int, innov: tuple) -> tuple[int, int] | None:
        """(encoder, first step over the gate) once an encoder has been over the gate on
        GATE_SAMPLES samples running, else None."""
        g2, over = self._g2, self._over
        for i in range(3):
            if innov[i] * innov[i] > g2[i]:
                if over[i] == 0:
                    self._first_over[i] = k
                over[i] += 1
                if over[i] >= GATE_SAMPLES:
                    return i, self._first_over[i]
            else:
                over[i] = 0
        return None

    def _set_gates(self) -> None:
        """The squared gates of this step from the noise seen so far: the encoders'
        gate^2 + (ENCODER_SIGMAS rms)^2, the drive's DRIVE_GATE^2 + (DRIVE_SIGMAS
        RATE_NOISE_GAIN rms_theta)^2 (rdip.feedback.supervisor has why)."""
        ms, g2 = self._ms, self._g2
        for i in range(3):
            g = self._gate[i]
            g2[i] = g * g + ENCODER_SIGMAS * ENCODER_SIGMAS * ms[i]
        c = DRIVE_SIGMAS * RATE_NOISE_GAIN
        self._drive_g2 = DRIVE_GATE * DRIVE_GATE + c * c * ms[0]

    def _learn_noise(self, innov: tuple) -> None:
        """A tracked step's innovations into their running mean squares: a plain mean over each
        encoder's first NOISE_SAMPLES, then exponentially weighted, capped at NOISE_MAX counts
        squared. A sample beyond its gate is a suspect, not noise, and is left out: a fault's
        first samples do not widen the gate that is to find it."""
        ms, n, g2, cap = self._ms, self._n, self._g2, self._ms_max
        for i in range(3):
            e2 = innov[i] * innov[i]
            if e2 > g2[i]:
                continue
            if n[i] < NOISE_SAMPLES:
                n[i] += 1
            m = ms[i] + (e2 - ms[i]) / n[i]
            ms[i] = m if m < cap[i] else cap[i]

    # ---- the safe stop ------------------------------------------------------------------------

    def _fault(self, k: int, ph, why: str, theta_bad_since: int | None, frozen: bool) -> float:
        """Stop tracking at step k: record why, pick the brake's arm estimate
        (rdip.feedback.safe_stop.Brake.start), start braking."""
        self.mode = "fault"
        self.fault_reason = why
        b = self.brake
        b.start(self.arm, k, theta_bad_since, frozen)
        self.fault = FaultRecord(
            step=k,
            reason=why,
            phase=ph.label,
            u_max=ph.u_max,
            theta_limit=ph.theta_max + self.theta_margin,
            brake_start=k + self.delay_steps,
            arm_rate=", then ".join(b.sources),
            arm_rate_at_fault=b.w,
        )
        return self._brake_command(k)

    def _brake_step(self, k: int, y: np.ndarray) -> float:
        if self.mode == "stopped":
            return 0.0
        self.mode = "brake"
        gate2 = self._g2[0] if self._gate is not None else None
        self.brake.observe(k, float(y[0]), self.arm, gate2)
        self.fault.arm_rate = ", then ".join(self.brake.sources)
        return self._brake_command(k)

    def _brake_command(self, k: int) -> float:
        """The brake's command of step k; once the arm is at rest: stopped, u = 0, the drive
        disabled."""
        b = self.brake
        self.x_est = self.x_est.copy()
        self.x_est[0], self.x_est[3] = b.theta, b.w
        u = b.command(k, self.arm, self.fault.u_max)
        if u is None:
            self.mode = "stopped"
            self.drive_enabled = False
            self.fault.at_rest = k
            return 0.0
        return u


_PI = np.pi
_TWO_PI = 2 * np.pi


def _clip(u: float, limit: float) -> float:
    return -limit if u < -limit else (limit if u > limit else u)
