"""Independent verification of a trajectory: nothing is taken from the solver's word.

Checks (each figure is recorded, each failure gives a reason):
  boundary     |x(0) - x0|, |x(T) - xT| (max over states) <= `bc_tol`
  limits       every path limit on a dense grid *between* knots, using the trajectory's own
               interpolant; use in % of each limit, pass if <= 100 % (1 + `limit_tol`)
  dynamics     from each knot, integrate the model accurately to the next knot under the
               interpolated u; the largest state error over all intervals (angles, and all states)
  collocation  OptimTraj-style error per segment: integral of |x_interp' - f(x_interp, u_interp)|
               (5-point Gauss-Legendre), the largest over segments, per state
  window       (sampled files) from every sample, integrate `window` seconds under the file's u
               linearly interpolated: largest |alpha|, |beta| miss of the file's own states
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from rdip.core.integrate import propagate_intervals, propagate_windows
from rdip.core.model import NX, dynamics
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)


@dataclass(frozen=True)
class Tolerances:
    """Acceptance thresholds. dynamics_tol [rad]: largest angle error over one knot interval;
    window_tol [rad] over `window` [s] of the sampled file."""

    bc_tol: float = 1e-8
    limit_tol: float = 1e-6
    dynamics_tol: float = 5e-5
    window_tol: float = 1e-4
    window: float = 0.010


class Check(Enum):
    """What a failed verification check was about."""

    BOUNDARY = "boundary"
    LIMITS = "limits"
    DYNAMICS = "dynamics"
    WINDOW = "window"


# Failures a finer mesh cures: the interpolant's error falls with N (limit overshoots between
# the knots included); a missed boundary condition is no matter of the mesh.
MESH_FIXABLE = frozenset({Check.LIMITS, Check.DYNAMICS, Check.WINDOW})


@dataclass(frozen=True)
class Failure:
    """One failed check: its kind and the message for the user."""

    check: Check
    message: str


@dataclass(frozen=True)
class Verification:
    """Figures of one verification. `limit_use`: {limit name: max use in % of the limit};
    `failures` the checks that failed (empty when `passed`)."""

    passed: bool
    failures: tuple[Failure, ...]
    bc_error: float
    limit_use: dict[str, float]
    dynamics_error_angles: float
    dynamics_error_states: float
    dynamics_error_per_interval: np.ndarray = field(repr=False)
    collocation_error: float
    window_error: float | None = None

    @property
    def reasons(self) -> tuple[str, ...]:
        """The failure messages, in the order the checks ran."""
        return tuple(f.message for f in self.failures)

    @property
    def mesh_fixable(self) -> bool:
        """True when every failure is one that a finer mesh cures."""
        return all(f.check in MESH_FIXABLE for f in self.failures)

    def as_dict(self) -> dict:
        return {
            "passed": self.passed,
            "reasons": list(self.reasons),
            "failed_checks": [f.check.value for f in self.failures],
            "bc_error": self.bc_error,
            "limit_use_percent": self.limit_use,
            "dynamics_error_angles_rad": self.dynamics_error_angles,
            "dynamics_error_states": self.dynamics_error_states,
            "collocation_error": self.collocation_error,
            "window_error_rad": self.window_error,
        }


def limit_use(traj: Trajectory, problem: TransitionProblem, per_segment: int = 16) -> dict:
    """Max use of each path limit, in % of the limit, on `per_segment` points per segment."""
    s = np.linspace(0.0, 1.0, per_segment + 1)[:-1]
    tq = (traj.t[:-1, None] + s[None, :] * np.diff(traj.t)[:, None]).ravel()
    tq = np.append(tq, traj.T)
    x, u = traj.state(tq), traj.input(tq)
    lim = problem.limits
    use = {
        "theta": np.max(np.abs(x[:, 0])) / lim.theta_max,
        "theta_dot": np.max(np.abs(x[:, 3])) / lim.theta_dot_max,
        "u": np.max(np.abs(u)) / lim.u_max,
    }
    for name, idx, b in (("alpha", 1, lim.alpha_bounds), ("beta", 2, lim.beta_bounds)):
        if b:
            mid, half = (b[0] + b[1]) / 2, (b[1] - b[0]) / 2
            use[name] = np.max(np.abs(x[:, idx] - mid)) / half
    for name, idx, m in (("alpha_dot", 4, lim.alpha_dot_max), ("beta_dot", 5, lim.beta_dot_max)):
        if m:
            use[name] = np.max(np.abs(x[:, idx])) / m
    return {k: float(100 * v) for k, v in use.items()}


def knot_interval_errors(traj: Trajectory, problem: TransitionProblem) -> np.ndarray:
    """|x_integrated(t_k+1) - x_k+1| for every interval, shape (K-1, 7)."""
    h = np.diff(traj.t)
    ua, ub = traj.u[:-1], traj.u[1:]
    um = traj.input(traj.t[:-1] + h / 2)
    substeps = int(np.clip(np.ceil(np.max(h) / 5e-4), 2, 64))
    end = propagate_intervals(traj.x[:-1], ua, um, ub, h, problem.params, substeps)
    return np.abs(end - traj.x[1:])


def collocation_errors(traj: Trajectory, problem: TransitionProblem) -> np.ndarray:
    """Per segment and state, integral of |x_interp' - f(x_interp, u_interp)| dt, (K-1, 7)."""
    h = np.diff(traj.t)
    s = (_GL_NODES + 1) / 2
    tq = (traj.t[:-1, None] + s[None, :] * h[:, None]).ravel()
    resid = np.abs(traj.state_rate(tq) - dynamics(traj.state(tq), traj.input(tq), problem.params))
    resid = resid.reshape(h.size, s.size, NX)
    return np.einsum("ksn,s->kn", resid, _GL_WEIGHTS / 2) * h[:, None]


def window_error(traj: Trajectory, problem: TransitionProblem, window: float) -> float:
    """Largest |alpha|, |beta| miss after integrating `window` [s] from every sample of a
    uniformly sampled trajectory under its linearly interpolated u."""
    dt = np.diff(traj.t)
    steps = round(float(window / dt[0]))
    n_start = traj.t.size - steps
    if steps < 1 or n_start < 1:
        return 0.0
    idx = np.arange(n_start)[:, None] + np.arange(steps + 1)[None, :]
    x = propagate_windows(traj.x[:n_start], traj.u[idx], dt[idx[:, :-1]], problem.params, 2)
    return float(np.max(np.abs(x[:, 1:3] - traj.x[steps:, 1:3])))


def verify(
    traj: Trajectory,
    problem: TransitionProblem,
    tol: Tolerances | None = None,
    sampled: Trajectory | None = None,
) -> Verification:
    """Run every check on `traj` (and the window check on `sampled`, when given)."""
    tol = tol or Tolerances()
    failures: list[Failure] = []
    bc = float(max(np.max(np.abs(traj.x[0] - problem.x0)), np.max(np.abs(traj.x[-1] - problem.xT))))
    if not bc <= tol.bc_tol:
        failures.append(
            Failure(Check.BOUNDARY, f"boundary conditions miss by {bc:.2e} (> {tol.bc_tol:.0e})")
        )
    use = limit_use(traj, problem)
    over = {k: v for k, v in use.items() if not v <= 100 * (1 + tol.limit_tol)}
    for k, v in over.items():
        failures.append(
            Failure(Check.LIMITS, f"limit on {k} exceeded between knots: {v:.5f} % of the limit")
        )
    err = knot_interval_errors(traj, problem)
    err_angles = float(np.max(err[:, :3]))
    if not err_angles <= tol.dynamics_tol:
        failures.append(
            Failure(
                Check.DYNAMICS,
                f"dynamics error {err_angles:.2e} rad over a knot interval "
                f"(> {tol.dynamics_tol:.0e})",
            )
        )
    coll = float(np.max(collocation_errors(traj, problem)))
    win = None
    # The window check is the costliest; a trajectory already failing needs no more evidence.
    if sampled is not None and not failures:
        win = window_error(sampled, problem, tol.window)
        if not win <= tol.window_tol:
            failures.append(
                Failure(
                    Check.WINDOW,
                    f"sampled file misses alpha/beta by {win:.2e} rad over "
                    f"{tol.window * 1e3:.0f} ms windows (> {tol.window_tol:.0e})",
                )
            )
    return Verification(
        passed=not failures,
        failures=tuple(failures),
        bc_error=bc,
        limit_use=use,
        dynamics_error_angles=err_angles,
        dynamics_error_states=float(np.max(err)),
        dynamics_error_per_interval=np.max(err[:, :3], axis=1),
        collocation_error=coll,
        window_error=win,
    )
