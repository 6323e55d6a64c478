"""The rig's equations of motion (docs/reference/model.md, with the corrected `d2`), defined once.

`pendulum_terms` is the one definition: the mass-matrix form

    n(q) u + M(q) q_ddot + d(q, q_dot, theta_dot) = 0,     q = (alpha, beta),

written in CasADi symbols over the parameter vector `p = Params.vector()` (shape (NP,) = (21,)).
The state derivative, its Jacobians and every numeric function below are derived from it by
CasADi, so the optimiser, the linearisation and the simulator all see the same model.

State order `x = [theta, alpha, beta, theta_dot, alpha_dot, beta_dot, int_theta]`,
units `[rad, rad, rad, rad/s, rad/s, rad/s, rad s]`; input `u = theta_ddot` [rad/s^2].
Angles: alpha from the upward vertical (0 = up), beta relative to pendulum 1.

Joint friction (the damping term d): viscous c w plus Coulomb fc tanh(w / COULOMB_RATE) on each
pendulum joint (w = alpha_dot, or the relative beta_dot). The tanh is the smooth stand-in for
fc sign(w) that RK4, collocation and sensitivities need (docs/reference/model.md#joint-friction); with
fc = 0 the term is an exact 0 and every result is the viscous model's to the bit.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from rdip.core.params import Params

STATE_NAMES = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")
STATE_UNITS = ("rad", "rad", "rad", "rad/s", "rad/s", "rad/s", "rad s")
NX = 7
NU = 1
NP = len(Params.names())
_P_INDEX = Params.index()
# Regularisation rate w_eps [rad/s] of the Coulomb law fc tanh(w / w_eps): friction reaches
# 76 % of fc at w_eps, 99.9 % at 4 w_eps. Slow enough against the pendulums' rates (they turn
# around at tens of rad/s^2, so |w| < w_eps lasts ~1 ms per reversal, four 0.25 ms RK4 steps),
# and fast enough that RK4 at 1 kHz x 4 substeps stays accurate and stable: the law's slope
# fc / w_eps over the joints' effective inertia stays inside RK4's stability bound up to 37 % of
# the pendulums' gravity torques (Params accepts 10 %; docs/reference/model.md#joint-friction;
# tests/test_plant_imperfections.py checks the accuracy against 64 substeps).
COULOMB_RATE = 0.01


def _unpack(p):
    return {name: p[i] for name, i in _P_INDEX.items()}


def h_terms(p) -> dict:
    """The lumped parameters h1..h9 (docs/reference/model.md#equations-of-motion) plus c1, c2, fc1, fc2 and
    the constant arm-axis inertia J0 of both pendulums at alpha = beta = 0. `p`: CasADi or NumPy
    vector (NP,)."""
    q = _unpack(p)
    M1, M2, g = q["M1"], q["M2"], q["g"]
    l1, l2, L1, R1, r1, r2 = q["l1"], q["l2"], q["L1"], q["R1"], q["r1"], q["r2"]
    return {
        "h1": M1 * l1 * r1 + M2 * L1 * (R1 + r2) - q["Ixz1"],
        "h2": M2 * l2 * (R1 + r2) - q["Ixz2"],
        "h3": q["Ixx1"] + M1 * l1**2 + M2 * L1**2,
        "h4": M2 * L1 * l2,
        "h5": g * (M1 * l1 + M2 * L1),
        "h6": q["Ixx2"] + M2 * l2**2,
        "h7": M2 * g * l2,
        "h8": M1 * l1**2 + M2 * L1**2 + q["Iyy1"] - q["Izz1"],
        "h9": M2 * l2**2 + q["Iyy2"] - q["Izz2"],
        "c1": q["c1"],
        "c2": q["c2"],
        "fc1": q["fc1"],
        "fc2": q["fc2"],
        "J0": M1 * r1**2 + q["Izz1"] + M2 * (R1 + r2) ** 2 + q["Izz2"],
    }


def pendulum_terms(x, p):
    """Mass-matrix form `n u + M q_ddot + d = 0` of the two pendulum equations.

    x: CasADi SX (7,), p: CasADi SX (NP,). Returns (M (2x2), n (2x1), d (2x1)) as SX.
    """
    h = h_terms(p)
    a, b = x[1], x[2]
    thd, ad, bd = x[3], x[4], x[5]
    cb = ca.cos(b)
    m11 = h["h3"] + h["h6"] + 2 * h["h4"] * cb
    m12 = h["h6"] + h["h4"] * cb
    M = ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, h["h6"]))
    n = ca.vertcat(h["h1"] * ca.cos(a) + h["h2"] * ca.cos(a + b), h["h2"] * ca.cos(a + b))
    d1 = (
        -h["h4"] * ca.sin(b) * (2 * ad * bd + bd**2)
        - h["h5"] * ca.sin(a)
        - h["h7"] * ca.sin(a + b)
        + h["c1"] * ad
        - thd**2
        * (
            h["h8"] / 2 * ca.sin(2 * a)
            + h["h4"] * ca.sin(2 * a + b)
            + h["h9"] / 2 * ca.sin(2 * a + 2 * b)
        )
        # Coulomb friction last: with fc1 = 0 it adds an exact 0 (the viscous model's bits).
        + h["fc1"] * ca.tanh(ad / COULOMB_RATE)
    )
    # Corrected term: the paper prints sin(2a+2b) in place of sin(2a+b) inside the last bracket.
    d2 = (
        h["h4"] * ca.sin(b) * ad**2
        - h["h7"] * ca.sin(a + b)
        + h["c2"] * bd
        - thd**2
        * (h["h9"] / 2 * ca.sin(2 * a + 2 * b) + h["h4"] / 2 * (ca.sin(2 * a + b) - ca.sin(b)))
        + h["fc2"] * ca.tanh(bd / COULOMB_RATE)
    )
    return M, n, ca.vertcat(d1, d2)


def continuous_dynamics(x, u, p):
    """xdot = f(x, u, p) as CasADi SX, derived from `pendulum_terms` (explicit 2x2 solve)."""
    M, n, d = pendulum_terms(x, p)
    rhs = -(n * u + d)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    add = (M[1, 1] * rhs[0] - M[0, 1] * rhs[1]) / det
    bdd = (M[0, 0] * rhs[1] - M[1, 0] * rhs[0]) / det
    return ca.vertcat(x[3], x[4], x[5], u, add, bdd, x[0])


def energy_terms(x, p):
    """Mechanical energy of the two pendulums with the arm as a moving frame, split as
    T2 (pendulum rates squared), T1 (cross terms with theta_dot), T0 (theta_dot^2) and V
    (gravity, zero at the pivot height). Kinetic energy is T2 + T1 + T0. CasADi SX scalars."""
    h = h_terms(p)
    M, n, _ = pendulum_terms(x, p)
    a, b = x[1], x[2]
    thd, qd = x[3], x[4:6]
    T2 = 0.5 * ca.mtimes([qd.T, M, qd])
    # n(q) is the gradient of h1 sin a + h2 sin(a+b), so the cross term is theta_dot n(q)' q_dot.
    T1 = thd * ca.mtimes(n.T, qd)
    J = (
        h["J0"]
        + h["h8"] * ca.sin(a) ** 2
        + h["h9"] * ca.sin(a + b) ** 2
        + 2 * h["h4"] * ca.sin(a) * ca.sin(a + b)
    )
    T0 = 0.5 * thd**2 * J
    V = h["h5"] * ca.cos(a) + h["h7"] * ca.cos(a + b)
    return T2, T1, T0, V


class _Symbolic:
    """The CasADi Functions derived once per process from the one model definition."""

    def __init__(self) -> None:
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        p = ca.SX.sym("p", NP)
        f = continuous_dynamics(x, u, p)
        M, n, d = pendulum_terms(x, p)
        T2, T1, T0, V = energy_terms(x, p)
        self.x, self.u, self.p, self.f_expr = x, u, p, f
        self.f = ca.Function("rdip_f", [x, u, p], [f], ["x", "u", "p"], ["xdot"])
        self.jac = ca.Function(
            "rdip_jac",
            [x, u, p],
            [ca.jacobian(f, x), ca.jacobian(f, u)],
            ["x", "u", "p"],
            ["A", "B"],
        )
        self.mass = ca.Function("rdip_mass", [x, p], [M, n, d], ["x", "p"], ["M", "n", "d"])
        self.energy = ca.Function(
            "rdip_energy",
            [x, p],
            [T2 + T1 + T0 + V, T2, T1, T0, V],
            ["x", "p"],
            ["E", "T2", "T1", "T0", "V"],
        )


@functools.cache
def symbolic() -> _Symbolic:
    """The process-wide CasADi Functions `f`, `jac`, `mass`, `energy` (each takes p last)."""
    return _Symbolic()


def _batch(x: np.ndarray) -> tuple[np.ndarray, bool]:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1 and x.shape[0] == NX:
        return x[None, :], False
    if x.ndim == 2 and x.shape[1] == NX:
        return x, True
    raise ValueError(f"x: expected shape (7,) or (N, 7), got {x.shape}")


def _inputs(u, n: int) -> np.ndarray:
    u = np.asarray(u, dtype=float).reshape(-1)
    if u.size == 1:
        return np.full(n, u[0])
    if u.size != n:
        raise ValueError(f"u: expected a scalar or {n} values, got {u.size}")
    return u


def dynamics(x, u, params: Params | None = None) -> np.ndarray:
    """State derivative. x: (7,) or (N, 7); u: scalar or (N,) [rad/s^2]. Returns x's shape."""
    xb, batched = _batch(x)
    ub = _inputs(u, xb.shape[0])
    p = (params or Params()).vector()
    out = np.asarray(symbolic().f(xb.T, ub[None, :], p)).T
    return out if batched else out[0]


def linearize(x, u, params: Params | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians A = df/dx (7, 7) and B = df/du (7, 1) at (x, u); with x of shape (N, 7),
    A is (N, 7, 7) and B is (N, 7, 1)."""
    xb, batched = _batch(x)
    ub = _inputs(u, xb.shape[0])
    p = (params or Params()).vector()
    A, B = symbolic().jac(xb.T, ub[None, :], p)
    n = xb.shape[0]
    A = np.asarray(A).reshape(NX, n, NX).transpose(1, 0, 2)
    B = np.asarray(B).reshape(NX, n, NU).transpose(1, 0, 2)
    return (A, B) if batched else (A[0], B[0])


def mass_matrix_form(x, params: Params | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M (2, 2), n (2,), d (2,)) of `n u + M q_ddot + d = 0` at a single state x (7,)."""
    p = (params or Params()).vector()
    M, n, d = symbolic().mass(np.asarray(x, dtype=float), p)
    return np.asarray(M), np.asarray(n).ravel(), np.asarray(d).ravel()


def energy(x, params: Params | None = None) -> np.ndarray | float:
    """Total mechanical energy T + V [J] of the pendulums (arm as moving frame); x (7,) or (N, 7)."""
    return _energy_part(x, params, 0)


def jacobi_integral(x, params: Params | None = None) -> np.ndarray | float:
    """T2 - T0 + V [J]: the energy seen in the arm frame, conserved when the arm turns at a
    constant rate with no friction. x (7,) or (N, 7)."""
    xb, batched = _batch(x)
    p = (params or Params()).vector()
    _, T2, _, T0, V = symbolic().energy(xb.T, p)
    out = (np.asarray(T2) - np.asarray(T0) + np.asarray(V)).ravel()
    return out if batched else float(out[0])


def _energy_part(x, params: Params | None, index: int):
    xb, batched = _batch(x)
    p = (params or Params()).vector()
    out = np.asarray(symbolic().energy(xb.T, p)[index]).ravel()
    return out if batched else float(out[0])
