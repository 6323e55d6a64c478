"""The optimal control problem of one transition (docs/reference/feedforward.md), independent of how it is
transcribed or solved.

    minimise   w_T T + w_E integral_0^T u^2 dt
    subject to x' = f(x, u, p),  x(0) = x0,  x(T) = xT,
               |theta| <= theta_max, |theta_dot| <= theta_dot_max, |u| <= u_max,
               optional alpha/beta boxes and |alpha_dot|, |beta_dot| limits.

Fixed duration (the paper): w_T = 0, w_E = 1, T fixed. Minimum time: T free in [T_min, T_max],
w_T = 1 and a small w_E.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from rdip.core.model import NX
from rdip.core.params import Params
from rdip.feedforward.catalogue import Limits, Transition

# Minimum time: the small energy term that keeps u smooth where no limit is active. It costs
# time: 1e-4 * J (J ~ 2,000 rad^2/s^3) is 0.2 s, traded against T; at 1e-7 it is < 1 ms.
MIN_TIME_ENERGY_WEIGHT = 1e-7


@dataclass(frozen=True)
class TransitionProblem:
    """One transition's OCP. `T_bounds` is used only when `free_time` is set."""

    transition: Transition
    params: Params = field(default_factory=Params)
    free_time: bool = False
    T_bounds: tuple[float, float] = (0.3, 6.0)
    energy_weight: float = 1.0
    time_weight: float = 0.0
    limits_override: Limits | None = None
    dynamics: object | None = (
        None  # a CasADi Function (x (7), u (1), p (NP)) -> xdot; None: the rig
    )

    @property
    def f(self):
        """The dynamics the transcriptions use: the rig's model unless `dynamics` is given
        (tests pose problems with known answers this way)."""
        if self.dynamics is not None:
            return self.dynamics
        from rdip.core.model import symbolic

        return symbolic().f

    @property
    def limits(self) -> Limits:
        return self.limits_override or self.transition.limits

    @property
    def x0(self) -> np.ndarray:
        return self.transition.x0

    @property
    def xT(self) -> np.ndarray:
        return self.transition.xT

    @property
    def T(self) -> float:
        return self.transition.T

    @property
    def label(self) -> str:
        return f"transition {self.transition.label}"

    def minimum_time(self, energy_weight: float = MIN_TIME_ENERGY_WEIGHT) -> TransitionProblem:
        """The same transition with T free, minimising T + energy_weight * integral u^2."""
        return dataclasses.replace(
            self, free_time=True, energy_weight=energy_weight, time_weight=1.0
        )

    def with_limits(self, limits: Limits) -> TransitionProblem:
        return dataclasses.replace(self, limits_override=limits)

    def with_duration(self, T: float) -> TransitionProblem:
        return dataclasses.replace(self, transition=self.transition.with_(T=float(T)))

    def state_bounds(self, backoff: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Path bounds on x, shapes (7,), +-inf where unbounded; `backoff` tightens every
        finite limit by that fraction (so interpolants stay inside the true limits)."""
        lim = self.limits.scaled(1.0 - backoff) if backoff else self.limits
        lo, hi = np.full(NX, -np.inf), np.full(NX, np.inf)
        lo[0], hi[0] = -lim.theta_max, lim.theta_max
        lo[3], hi[3] = -lim.theta_dot_max, lim.theta_dot_max
        if lim.alpha_bounds:
            lo[1], hi[1] = lim.alpha_bounds
        if lim.beta_bounds:
            lo[2], hi[2] = lim.beta_bounds
        if lim.alpha_dot_max:
            lo[4], hi[4] = -lim.alpha_dot_max, lim.alpha_dot_max
        if lim.beta_dot_max:
            lo[5], hi[5] = -lim.beta_dot_max, lim.beta_dot_max
        return lo, hi

    def limited_states(self) -> tuple[int, ...]:
        """Indices of states with a finite path bound."""
        lo, hi = self.state_bounds()
        return tuple(int(i) for i in np.flatnonzero(np.isfinite(lo) | np.isfinite(hi)))
