"""Direct collocation transcriptions (Kelly, SIAM Review 59, 2017) of a `TransitionProblem`.

Both transcriptions use a uniform mesh of N segments, h = T / N, and one decision-vector layout:

    z = [ w_0, w_1, ..., w_{P-1}, T ],   w_j = (x_j (7), u_j (1)),

points j in time order. Trapezoidal: P = N + 1 knots. Hermite-Simpson (separated form): P = 2N + 1,
knots at even j and segment midpoints at odd j. T is always a decision variable; a fixed duration
is imposed by equal bounds. Boundary conditions and the path limits at the points are variable
bounds, so they hold exactly at every point.

Constraints g, segment by segment (segment k = [t_k, t_k+1]), in this order:
    trapezoidal:      x_k+1 - x_k - h/2 (f_k + f_k+1)                                  (7)
                      limited states of the quadratic interpolant at the segment middle (L)
    Hermite-Simpson:  x_k+1 - x_k - h/6 (f_k + 4 f_m + f_k+1)        (Simpson, 7)
                      x_m - (x_k + x_k+1)/2 - h/8 (f_k - f_k+1)      (Hermite, 7)
                      limited states of the cubic interpolant at s = 1/4, 3/4 (2 L), and the
                      quadratic u at s = 1/4, 3/4 (2)
L = number of states with a finite path bound. The interior-point limits make the limits hold
between the points, not only at them (verified afterwards on a dense grid). Minimum time
(`hull`): the u row at s = 1/4 becomes the middle Bernstein coefficient 2 u_m - (u_k + u_k+1)/2
of the quadratic u, and the limited states' rows at s = 1/4, 3/4 the inner Bernstein
coefficients x_k + h f_k / 3, x_k+1 - h f_k+1 / 3 of their cubic: each control polygon bounds
its polynomial on the whole segment (bang-bang inputs, arcs on the limits).

The NLP itself is built in CasADi by rdip.feedforward.nlp (expanded on coarse meshes, one
segment's function mapped over fine ones, with segment-wise derivatives).

Objective: time_weight * T + energy_weight * quadrature of u^2 consistent with the transcription
(trapezoid rule; Simpson rule). NLP parameters: the model parameter vector p (NP,) and the two
weights.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rdip.core.errors import choose
from rdip.core.interpolants import hermite_cubic, quadratic, trapezoid_midpoint
from rdip.core.model import NX, STATE_NAMES, symbolic
from rdip.feedforward.nlp import EXPAND_MAX_SEGMENTS, NW, CollocationNLP, build_nlp
from rdip.feedforward.problem import TransitionProblem


@dataclass(frozen=True)
class CollocationSolution:
    """Raw NLP solution. points: (P, 8) = [x (7), u]; t_points: (P,) [s]."""

    transcription: str
    n_segments: int
    T: float
    t_points: np.ndarray
    points: np.ndarray
    cost: float
    energy: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    constraint_violation: float
    active: tuple[str, ...]

    @property
    def x(self) -> np.ndarray:
        return self.points[:, :NX]

    @property
    def u(self) -> np.ndarray:
        return self.points[:, NX]


class Transcription:
    """Base: subclasses define the points per segment, defects and interpolants."""

    name: str = ""
    points_per_segment: int = 1  # points added per segment beyond the first knot

    def n_points(self, n_segments: int) -> int:
        return self.points_per_segment * n_segments + 1

    def point_times(self, T: float, n_segments: int) -> np.ndarray:
        return np.linspace(0.0, T, self.n_points(n_segments))

    # -- to be defined by subclasses ----------------------------------------------------------
    def _segment_constraints(self, X, U, F, h, limited, hull=False):  # pragma: no cover
        raise NotImplementedError

    def _energy_quadrature(self, U, h):  # pragma: no cover - abstract
        raise NotImplementedError

    def interior_bounds(self, lo, hi, u_max, limited) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError  # pragma: no cover - abstract

    # -- NLP ------------------------------------------------------------------------------------
    def nlp(
        self,
        n_segments: int,
        limited: tuple[int, ...],
        f=None,
        expand: bool | None = None,
        hull: bool = False,
    ) -> CollocationNLP:
        """The NLP on n_segments. `expand` (default: N <= EXPAND_MAX_SEGMENTS): one SX graph,
        slow to build but fast to iterate; else the segment's SX function mapped over the
        mesh, built in ~0.05 s at any N (the same NLP; with the segment-wise derivatives, as
        fast per iteration as the expanded one, HS N = 150: 9.7 ms). `hull`: bound
        u between the points by its control polygon (minimum time: bang-bang inputs)."""
        f = f if f is not None else symbolic().f
        if expand is None:
            expand = n_segments <= EXPAND_MAX_SEGMENTS
        return build_nlp(self, n_segments, limited, f, expand, hull)

    def solve(
        self,
        problem: TransitionProblem,
        n_segments: int,
        guess: np.ndarray,
        T_guess: float | None = None,
        max_iter: int = 3000,
        backoff: float = 1e-4,
        warm: bool | str = False,
        expand: bool | None = None,
    ) -> CollocationSolution:
        """Solve from `guess` (P, 8) on this transcription's points. Never raises on solver
        failure: `success` and `status` say what happened. Path limits are imposed tightened by
        the fraction `backoff`, so that the interpolant between the constrained points stays
        inside the true limits (checked by `rdip.feedforward.verify`). `warm`: the guess is already close
        to a solution (refinement), so the barrier starts small and the guess is kept nearly
        as given instead of being pushed into the interior. `expand`: as for `nlp`."""
        limited = problem.limited_states()
        nlp = self.nlp(n_segments, limited, problem.f, expand, hull=problem.free_time)
        P = self.n_points(n_segments)
        if guess.shape != (P, NW):
            raise ValueError(f"guess: expected shape ({P}, {NW}), got {guess.shape}")
        lbx, ubx = _variable_bounds(problem, P, backoff)
        lbg, ubg = self._constraint_bounds(problem, n_segments, limited, backoff)
        z0 = np.concatenate([guess.reshape(-1), [T_guess or problem.T]])
        p = np.concatenate([problem.params.vector(), [problem.time_weight, problem.energy_weight]])
        solver = nlp.solver(max_iter, warm)
        t0 = time.perf_counter()
        sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p)
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        z = np.asarray(sol["x"]).ravel()
        g = np.asarray(sol["g"]).ravel()
        T = float(z[-1])
        points = z[:-1].reshape(P, NW)
        viol = float(
            max(
                np.max(np.maximum(lbg - g, 0), initial=0), np.max(np.maximum(g - ubg, 0), initial=0)
            )
        )
        energy = float(nlp.energy_fn(z))
        return CollocationSolution(
            transcription=self.name,
            n_segments=n_segments,
            T=T,
            t_points=self.point_times(T, n_segments),
            points=points,
            cost=float(sol["f"]),
            energy=energy,
            status=str(stats["return_status"]),
            success=bool(stats["success"]),
            iterations=int(stats["iter_count"]),
            solve_time=elapsed,
            constraint_violation=viol,
            active=_active_constraints(problem, points, T, lbx, ubx),
        )

    def _constraint_bounds(self, problem, n_segments, limited, backoff=0.0):
        lo, hi = problem.state_bounds(backoff)
        ilo, ihi = self.interior_bounds(lo, hi, problem.limits.u_max * (1 - backoff), limited)
        n_def = self.n_defects
        seg_lo = np.concatenate([np.zeros(n_def), ilo])
        seg_hi = np.concatenate([np.zeros(n_def), ihi])
        return np.tile(seg_lo, n_segments), np.tile(seg_hi, n_segments)


class Trapezoidal(Transcription):
    """Trapezoidal collocation: u linear, x quadratic on each segment."""

    name = "trapezoidal"
    points_per_segment = 1
    n_defects = NX

    def _segment_constraints(self, X, U, F, h, limited, hull=False):
        xk, xk1 = X[:, :-1], X[:, 1:]  # u is linear: no overshoot, `hull` changes nothing
        fk, fk1 = F[:, :-1], F[:, 1:]
        defect = xk1 - xk - h / 2 * (fk + fk1)
        mid = trapezoid_midpoint(xk, fk, fk1, h)
        rows = [defect] + [mid[i, :] for i in limited]
        return ca.vertcat(*rows)

    def _energy_quadrature(self, U, h):
        return h / 2 * (ca.sumsqr(U[:, :-1]) + ca.sumsqr(U[:, 1:]))

    def interior_bounds(self, lo, hi, u_max, limited):
        return lo[list(limited)], hi[list(limited)]


class HermiteSimpson(Transcription):
    """Hermite-Simpson collocation (separated form): u quadratic, x cubic on each segment."""

    name = "hermite-simpson"
    points_per_segment = 2
    n_defects = 2 * NX

    def _segment_constraints(self, X, U, F, h, limited, hull=False):
        xk, xm, xk1 = X[:, 0:-1:2], X[:, 1::2], X[:, 2::2]
        fk, fm, fk1 = F[:, 0:-1:2], F[:, 1::2], F[:, 2::2]
        uk, um, uk1 = U[:, 0:-1:2], U[:, 1::2], U[:, 2::2]
        simpson = xk1 - xk - h / 6 * (fk + 4 * fm + fk1)
        hermite = xm - (xk + xk1) / 2 - h / 8 * (fk - fk1)
        rows = [simpson, hermite]
        if hull:
            # The inner Bernstein coefficients of the limited states' cubic: inside the
            # limits, the whole cubic is. theta_dot rides its limit on arcs entered at full
            # u, and its cubic overshot by up to 0.08 % between s = 1/4 and 3/4 (transition 7
            # failed the limit check up to N = 800).
            rows += [(xk + h * fk / 3)[i, :] for i in limited]
            rows += [(xk1 - h * fk1 / 3)[i, :] for i in limited]
        else:
            for s in (0.25, 0.75):
                xs = hermite_cubic(xk, xk1, fk * h, fk1 * h, s)
                rows += [xs[i, :] for i in limited]
        if hull:
            # The middle Bernstein coefficient of the quadratic u: inside the limits, the
            # whole quadratic is (its control polygon holds it). Bang-bang inputs overshoot
            # between s = 1/4 and 3/4 by up to 4 % otherwise.
            rows += [2 * um - (uk + uk1) / 2, quadratic(uk, um, uk1, 0.75)]
        else:
            rows += [quadratic(uk, um, uk1, s) for s in (0.25, 0.75)]
        return ca.vertcat(*rows)

    def _energy_quadrature(self, U, h):
        return h / 6 * (ca.sumsqr(U[:, 0:-1:2]) + 4 * ca.sumsqr(U[:, 1::2]) + ca.sumsqr(U[:, 2::2]))

    def interior_bounds(self, lo, hi, u_max, limited):
        idx = list(limited)
        ilo = np.concatenate([lo[idx], lo[idx], [-u_max, -u_max]])
        ihi = np.concatenate([hi[idx], hi[idx], [u_max, u_max]])
        return ilo, ihi


TRANSCRIPTIONS: dict[str, Transcription] = {t.name: t for t in (Trapezoidal(), HermiteSimpson())}


def get_transcription(name: str) -> Transcription:
    return choose(TRANSCRIPTIONS, name, "transcription")


def _variable_bounds(problem: TransitionProblem, P: int, backoff: float = 0.0):
    lo, hi = problem.state_bounds(backoff)
    u_max = problem.limits.u_max * (1 - backoff)
    lbw = np.tile(np.append(lo, -u_max), (P, 1))
    ubw = np.tile(np.append(hi, u_max), (P, 1))
    lbw[0, :NX] = ubw[0, :NX] = problem.x0
    lbw[-1, :NX] = ubw[-1, :NX] = problem.xT
    if problem.free_time:
        T_lo, T_hi = problem.T_bounds
    else:
        T_lo = T_hi = problem.T
    return np.append(lbw.ravel(), T_lo), np.append(ubw.ravel(), T_hi)


def _active_constraints(problem, points, T, lbx, ubx, rel: float = 1e-3) -> tuple[str, ...]:
    """Names of path limits that the solution touches (within `rel` of the limit)."""
    names = (*STATE_NAMES, "u")
    P = points.shape[0]
    lb = lbx[:-1].reshape(P, NW)[1:-1]
    ub = ubx[:-1].reshape(P, NW)[1:-1]
    inner = points[1:-1]
    active = []
    for i, name in enumerate(names):
        scale = max(1.0, float(np.max(np.abs(np.where(np.isfinite(ub[:, i]), ub[:, i], 0)))))
        at = (np.isfinite(ub[:, i]) & (inner[:, i] >= ub[:, i] - rel * scale)) | (
            np.isfinite(lb[:, i]) & (inner[:, i] <= lb[:, i] + rel * scale)
        )
        if np.any(at):
            active.append(f"{name} ({int(np.sum(at))} points)")
    if problem.free_time and (
        T <= problem.T_bounds[0] * (1 + rel) or T >= problem.T_bounds[1] * (1 - rel)
    ):
        active.append("T bound")
    return tuple(active)
