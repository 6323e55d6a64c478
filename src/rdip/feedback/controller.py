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
  safety     |theta| beyond its limit + `theta_margin`, or a pendulum more than `neighbourhood`
             rad (wrapped) from where it should be: mode 'fault', u = 0 from then on, and
             `fault_reason` says why
"""

from __future__ import annotations

import numpy as np

from rdip.core.model import NX
from rdip.feedback.schedule import NE, Schedule


class TransitionController:
    """Runs the schedule: hold, transition, hold, ... (docs/feedback.md)."""

    def __init__(
        self,
        schedule: Schedule,
        delay_steps: int = 1,
        theta_margin: float = 0.5,
        neighbourhood: float = 1.0,
    ):
        if delay_steps not in (0, 1):
            raise ValueError(f"delay_steps: expected 0 or 1, got {delay_steps}")
        self.schedule = schedule
        self.delay_steps = delay_steps
        self.theta_margin = theta_margin
        self.neighbourhood = neighbourhood
        self.reset()

    def reset(self) -> None:
        self._dx_pred = np.zeros(NE)
        self._full = np.zeros(NX)
        self._dx7 = 0.0
        self._u_next = 0.0
        self._phase = None
        self.mode = "hold"
        self.fault_reason: str | None = None
        self.x_est = np.zeros(NX)
        self.x_ref = np.zeros(NX)
        self.phase_label = ""

    def _fault(self, why: str) -> float:
        self.mode = "fault"
        self.fault_reason = why
        self._u_next = 0.0
        return 0.0

    def step(self, k: int, y: np.ndarray) -> float:
        """Measured angles y = (theta, alpha, beta) [rad] at step k -> u [rad/s^2]."""
        if self.mode == "fault":
            return 0.0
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
        innov = np.array((d0 - pred[0], d1 - pred[1], d2 - pred[2]))
        full = self._full
        full[:NE] = pred + L @ innov
        full[NE] = self._dx7
        self.x_ref = x_ref
        self.x_est = x_ref + full
        if abs(y[0]) > ph.theta_max + self.theta_margin:
            return self._fault(
                f"{ph.label}: |theta| = {abs(y[0]):.3f} rad exceeds the limit "
                f"{ph.theta_max:g} rad + margin {self.theta_margin:g} rad"
            )
        if abs(d1) > self.neighbourhood or abs(d2) > self.neighbourhood:
            which, far = (
                ("pendulum 1 (alpha)", abs(d1))
                if abs(d1) >= abs(d2)
                else ("pendulum 2 (beta)", abs(d2))
            )
            return self._fault(
                f"{ph.label}: {which} is {far:.2f} rad from its reference "
                f"(> {self.neighbourhood:g} rad)"
            )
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


_PI = np.pi
_TWO_PI = 2 * np.pi


def _clip(u: float, limit: float) -> float:
    return -limit if u < -limit else (limit if u > limit else u)
