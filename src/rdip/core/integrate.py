"""Fixed-step integration of the model: the one classical RK4 of the package, and accurate
propagation of many independent intervals at once (verification).

`rk4` is the integrator every CasADi-built step uses: the simulated rig's 1 kHz sample, the
propagation below, and identification's output-error simulation (`rdip.identify.simulate`).

Each propagated interval starts at its own state and runs for its own duration h under an input that is
quadratic in time through (0, u_a), (h/2, u_m), (h, u_b); a linear input is the special case
u_m = (u_a + u_b) / 2. Classical RK4 with `substeps` steps per interval, built in CasADi from the
one model definition and mapped over the batch.

Accuracy: RK4's global error is O((h/substeps)^4). With the rig's fastest mode at ~13.5 rad/s and
steps of at most 0.5 ms, (lambda dt)^4 ~ 2e-15; the tests check it against SciPy's DOP853.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from rdip.core.interpolants import quadratic
from rdip.core.model import NX, symbolic
from rdip.core.params import Params


def rk4(rhs, z, h, substeps: int = 1):
    """`substeps` classical RK4 steps of length h / substeps from z over an interval of length
    h. `rhs(z, s)` is the time derivative at the fraction s in [0, 1] of the interval (inputs
    that vary over the interval are evaluated there). Works on CasADi symbols and arrays."""
    dt = h / substeps
    for i in range(substeps):
        s0, sm, s1 = i / substeps, (i + 0.5) / substeps, (i + 1) / substeps
        k1 = rhs(z, s0)
        k2 = rhs(z + dt / 2 * k1, sm)
        k3 = rhs(z + dt / 2 * k2, sm)
        k4 = rhs(z + dt * k3, s1)
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


@functools.cache
def _interval_step(substeps: int) -> ca.Function:
    f = symbolic().f
    x0 = ca.SX.sym("x0", NX)
    ua, um, ub, h = ca.SX.sym("ua"), ca.SX.sym("um"), ca.SX.sym("ub"), ca.SX.sym("h")
    p = ca.SX.sym("p", symbolic().p.shape[0])
    x = rk4(lambda z, s: f(z, quadratic(ua, um, ub, s), p), x0, h, substeps)
    return ca.Function(f"rk4_interval_{substeps}", [x0, ua, um, ub, h, p], [x])


@functools.cache
def _mapped(substeps: int, n: int) -> ca.Function:
    return _interval_step(substeps).map(n, "serial")


def propagate_intervals(
    x0: np.ndarray, u_a, u_m, u_b, h, params: Params | None = None, substeps: int = 16
) -> np.ndarray:
    """End states of independent intervals. x0: (M, 7); u_a, u_m, u_b, h: scalars or (M,)
    [rad/s^2, s]. Returns (M, 7)."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    M = x0.shape[0]
    cols = [np.broadcast_to(np.asarray(v, dtype=float), (M,))[None, :] for v in (u_a, u_m, u_b, h)]
    p = (params or Params()).vector()
    fn = _mapped(substeps, M)
    out = fn(x0.T, *cols, np.repeat(p[:, None], M, axis=1))
    return np.asarray(out).T


def simulate_linear_input(
    x0: np.ndarray, t: np.ndarray, u: np.ndarray, params: Params | None = None, substeps: int = 4
) -> np.ndarray:
    """Integrate from x0 (7,) over the grid t (K,) under u linearly interpolated between the
    samples u (K,). Returns the states at the grid times, (K, 7)."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    step = _interval_step(substeps)
    p = (params or Params()).vector()
    out = np.empty((t.size, NX))
    out[0] = x0
    x = ca.DM(np.asarray(x0, dtype=float))
    for k in range(t.size - 1):
        x = step(x, u[k], (u[k] + u[k + 1]) / 2, u[k + 1], t[k + 1] - t[k], p)
        out[k + 1] = np.asarray(x).ravel()
    return out


@functools.cache
def _window(steps: int, substeps: int) -> ca.Function:
    """`steps` consecutive linear-input intervals from one start: (x0, u (steps+1), dt) -> x."""
    step = _interval_step(substeps)
    x0 = ca.SX.sym("x0", NX)
    u = ca.SX.sym("u", steps + 1)
    dt = ca.SX.sym("dt", steps)
    p = ca.SX.sym("p", symbolic().p.shape[0])
    x = x0
    for j in range(steps):
        x = step(x, u[j], (u[j] + u[j + 1]) / 2, u[j + 1], dt[j], p)
    return ca.Function(f"window_{steps}_{substeps}", [x0, u, dt, p], [x])


@functools.cache
def _mapped_window(steps: int, substeps: int, n: int) -> ca.Function:
    return _window(steps, substeps).map(n, "serial")


def propagate_windows(
    x0: np.ndarray, u: np.ndarray, dt: np.ndarray, params: Params | None = None, substeps: int = 4
) -> np.ndarray:
    """End states of M windows of `steps` linear-input intervals each. x0: (M, 7);
    u: (M, steps + 1) [rad/s^2]; dt: (M, steps) [s]. Returns (M, 7)."""
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    M, steps = dt.shape
    p = (params or Params()).vector()
    fn = _mapped_window(steps, substeps, M)
    return np.asarray(
        fn(x0.T, np.asarray(u, float).T, np.asarray(dt, float).T, np.repeat(p[:, None], M, axis=1))
    ).T
