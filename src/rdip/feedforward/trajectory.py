"""A feedforward trajectory and its transcription-consistent interpolant.

Interpolants (the formulas live in `rdip.core.interpolants`, shared with the transcriptions):
    hermite-simpson: x cubic Hermite through (x_k, f_k), (x_k+1, f_k+1); u quadratic through
                     u_k, u_mid, u_k+1;
    trapezoidal:     x quadratic, x_k + f_k tau + tau^2 / (2 h) (f_k+1 - f_k); u linear;
    sampled:         a uniformly sampled file: x cubic Hermite with the model's f at the samples,
                     u linear (what a 1 kHz controller interpolates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdip.core.interpolants import (
    hermite_cubic,
    hermite_cubic_rate,
    linear,
    quadratic,
    trapezoid_rate,
    trapezoid_state,
)
from rdip.core.model import NX, dynamics
from rdip.core.params import Params

KINDS = ("hermite-simpson", "trapezoidal", "sampled")


@dataclass(frozen=True)
class Trajectory:
    """x*(t), u*(t) on knots. t: (K,) [s]; x: (K, 7); u: (K,) [rad/s^2]; u_mid: (K-1,) for
    Hermite-Simpson (the midpoint inputs), else None; xdot: (K, 7) the model's f at the knots."""

    kind: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xdot: np.ndarray
    u_mid: np.ndarray | None = None

    @classmethod
    def from_knots(cls, kind: str, t, x, u, params: Params, u_mid=None) -> Trajectory:
        if kind not in KINDS:
            raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
        t, x, u = np.asarray(t, float), np.asarray(x, float), np.asarray(u, float)
        return cls(
            kind,
            t,
            x,
            u,
            dynamics(x, u, params),
            None if u_mid is None else np.asarray(u_mid, float),
        )

    @classmethod
    def from_solution(cls, sol, params: Params) -> Trajectory:
        """From a `CollocationSolution` (its points include the HS midpoints)."""
        if sol.transcription == "hermite-simpson":
            pts = sol.points
            return cls.from_knots(
                "hermite-simpson",
                sol.t_points[::2],
                pts[::2, :NX],
                pts[::2, NX],
                params,
                u_mid=pts[1::2, NX],
            )
        return cls.from_knots("trapezoidal", sol.t_points, sol.x, sol.u, params)

    @property
    def T(self) -> float:
        return float(self.t[-1])

    @property
    def n_segments(self) -> int:
        return self.t.size - 1

    def _locate(self, tq: np.ndarray):
        k = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, self.n_segments - 1)
        h = self.t[k + 1] - self.t[k]
        s = np.clip((tq - self.t[k]) / h, 0.0, 1.0)
        return k, h, s

    def input(self, tq) -> np.ndarray:
        """u*(tq), tq: (M,) [s] -> (M,)."""
        tq = np.atleast_1d(np.asarray(tq, float))
        k, _, s = self._locate(tq)
        u0, u1 = self.u[k], self.u[k + 1]
        if self.kind == "hermite-simpson":
            return quadratic(u0, self.u_mid[k], u1, s)
        return linear(u0, u1, s)

    def _segments(self, tq):
        """For query times tq (M,): s, h as (M, 1) and the segment end values x, f (M, 7)."""
        tq = np.atleast_1d(np.asarray(tq, float))
        k, h, s = self._locate(tq)
        return s[:, None], h[:, None], self.x[k], self.x[k + 1], self.xdot[k], self.xdot[k + 1]

    def state(self, tq) -> np.ndarray:
        """x*(tq), tq: (M,) [s] -> (M, 7)."""
        s, h, x0, x1, f0, f1 = self._segments(tq)
        if self.kind == "trapezoidal":
            return trapezoid_state(x0, f0, f1, s, h)
        return hermite_cubic(x0, x1, f0, f1, s, h)

    def state_rate(self, tq) -> np.ndarray:
        """d/dt of the state interpolant at tq -> (M, 7) (for collocation-error checks)."""
        s, h, x0, x1, f0, f1 = self._segments(tq)
        if self.kind == "trapezoidal":
            return trapezoid_rate(f0, f1, s)
        return hermite_cubic_rate(x0, x1, f0, f1, s, h)

    def time_reversed(self, params: Params) -> Trajectory:
        """The motion run backwards: x(T - t) with rates and int_theta negated, u kept. With no
        friction it solves the reverse transition (the dynamics are time-reversible). The
        interpolant kind is kept; the Hermite-Simpson midpoint inputs reverse with it."""
        t = self.T - self.t[::-1]
        x = self.x[::-1].copy()
        x[:, 3:7] *= -1
        x[:, 6] -= x[0, 6]  # int_theta restarts at 0: integral over the reversed path
        u_mid = None if self.u_mid is None else self.u_mid[::-1].copy()
        return Trajectory.from_knots(self.kind, t, x, self.u[::-1].copy(), params, u_mid)

    def sample(self, rate: float, params: Params) -> Trajectory:
        """The trajectory on a uniform grid of `rate` [Hz] from 0 to T (both included; the last
        step is shortened if T is not a multiple of 1/rate)."""
        n = int(np.floor(self.T * rate + 1e-9))
        t = np.arange(n + 1) / rate
        if self.T - t[-1] > 1e-12:
            t = np.append(t, self.T)
        t[-1] = self.T
        return Trajectory.from_knots("sampled", t, self.state(t), self.input(t), params)
