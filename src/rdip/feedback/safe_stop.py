"""The safe stop (docs/reference/reliability.md#safe-stop): from a fault on, the arm is braked to rest.

`Brake` holds what the brake acts on: the arm's rate and angle, from the theta encoder or,
when that encoder is at fault, reckoned from the last reading it was trusted and the commands
applied since (`ArmMonitor`, rdip.feedback.supervisor); it trusts the encoder again once a
rate window clear of the fault agrees (not after a freeze). Its command is
u = -clip(w / tau, -u_max, u_max), w predicted to the sample the command applies over; once
|w| < rest_rate on REST_SAMPLES samples running the arm is at rest (the controller then
disables the drive). The controller (rdip.feedback.controller) decides when to stop.
"""

from __future__ import annotations

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.feedback.supervisor import RATE_WINDOW, REST_SAMPLES, RETRUST_RATE, ArmMonitor


class Brake:
    """The brake's arm estimate: rate `w` [rad/s] and angle `theta` [rad]; `sources` where the
    rate came from, in order ('theta encoder', 'dead reckoning', 'theta encoder again')."""

    def __init__(self, delay_steps: int, tau: float, rest_rate: float):
        self.delay_steps = delay_steps
        self.tau = tau
        self.rest_rate = rest_rate
        self.w = 0.0
        self.theta = 0.0
        self.reckoning = False
        self.retrust_from: int | None = None
        self.sources: list[str] = []
        self.rest = 0

    def start(self, arm: ArmMonitor, k: int, theta_bad_since: int | None, frozen: bool) -> None:
        """The arm estimate at the fault (step k): the encoder's, or, with the theta encoder at
        fault since `theta_bad_since`, reckoned from the last reading before it (the first of a
        run of identical readings ending there; a freeze's own reckoning when `frozen`)."""
        if theta_bad_since is None:
            self.w, self.theta = arm.rate, arm.theta[-1]
            self.sources = ["theta encoder"]
            return
        if frozen and arm.reckoned is not None:
            self.w, self.theta = arm.reckoned
        else:
            self.w, self.theta = arm.reckon(arm.last_moving(theta_bad_since - 1), k)
        self.distrust(None if frozen else theta_bad_since)

    def distrust(self, retrust_after: int | None) -> None:
        """Reckon the arm from now on; trust the encoder again (not after a freeze: None) once
        a rate window clear of `retrust_after` agrees."""
        self.reckoning = True
        self.retrust_from = None if retrust_after is None else retrust_after + RATE_WINDOW
        self.sources.append("dead reckoning")

    def observe(self, k: int, y_theta: float, arm: ArmMonitor, gate2: float | None) -> None:
        """Step k's arm estimate from the theta reading `y_theta` [rad]: reckoned while the
        encoder is distrusted, else the encoder's unless the reading leaves the arm's own
        kinematics by more than the gate (squared, `gate2` [rad^2]; None: no check)."""
        dt = SAMPLE_PERIOD
        a = arm.applied(k - 1)
        w_pred = self.w + a * dt
        th_pred = self.theta + self.w * dt + 0.5 * a * dt * dt
        if self.reckoning:
            self.w, self.theta = w_pred, th_pred
            if (
                self.retrust_from is not None
                and k >= self.retrust_from
                and arm.run < RATE_WINDOW
                and abs(arm.rate - w_pred) < RETRUST_RATE
            ):
                self.reckoning = False
                self.sources.append("theta encoder again")
        elif gate2 is not None and (y_theta - th_pred) * (y_theta - th_pred) > gate2:
            # The reading left the arm's own kinematics: a glitch after the fault.
            self.w, self.theta = w_pred, th_pred
            self.distrust(k)
        if not self.reckoning:
            self.w, self.theta = arm.rate, float(y_theta)

    def command(self, k: int, arm: ArmMonitor, u_max: float) -> float | None:
        """u [rad/s^2] of step k, or None once the arm has been at rest on REST_SAMPLES samples
        running (then u = 0 and the drive is disabled)."""
        self.rest = self.rest + 1 if abs(self.w) < self.rest_rate else 0
        if self.rest >= REST_SAMPLES:
            return None
        w = self.w + arm.applied(k) * SAMPLE_PERIOD if self.delay_steps else self.w
        u = -w / self.tau
        return -u_max if u < -u_max else (u_max if u > u_max else u)
