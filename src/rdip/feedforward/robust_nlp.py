"""The robust transcription: Hermite-Simpson on the transition's state augmented with the
closed-loop sensitivities to a few parameter directions (rdip.feedforward.robust).

Sensitivity to a relative parameter error e along the unit direction v_d (v_d[g] = 0: g is
not perturbed), the continuous counterpart of `rdip.feedback.sensitivity`'s X v_d:

    S_d' = (A(x, u) - B(x, u) K(t)) S_d + F(x, u) c_d,   S_d(0) = 0,   c_d = p * v_d,

A, B, F = df/dx, df/du, df/dp derived by CasADi from the one model (problem.f). Two ways to
get K(t), u = u* - K (x - x*):
    riccati  the gains of the trajectory being optimised: the differential Riccati equation
             as states, P' = -(A'P + PA - P B K + Q), K = B'P / r, P(T) = H, P = D P~ D
             (D diagonal: P spans 1e0..1e5); x_a = [x (7), triu P~ (28), S_1..S_nd]
    frozen   K (7,) given at every point (the gains of a previous trajectory);
             x_a = [x, S_1..S_nd]
and, with no directions, the plain transition x_a = x (the proximity refinement).

Decision vector z = [w_0, ..., w_{P-1}, s], w_j = (x_a,j, u_j), P = 2N + 1 points (midpoints at
odd j), s the epigraph variable of the largest theta variance. Constraints per segment: the
Hermite-Simpson defects of x_a and the interior limits, reused from
`rdip.feedforward.transcription.HermiteSimpson`; then per point s - sigma_theta,j^2 >= 0.
Bounds: the transcription's on x and u, S_d(0) = 0, P~(T) from H.

Cost (sigma_d = level / sqrt(3) S_d: the standard deviation for parameters uniform within
+-level; summed over directions it approximates the sum over all parameters):
    integral u^2 dt + w_max s + w_path (1/T) integral sum_d sigma_d,theta^2 dt
        + w_pend sum_d (sigma_d,alpha(T)^2 + sigma_d,beta(T)^2) + rho mean_j |x_j - x_ref,j|^2.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rdip.core.integrate import rk4
from rdip.core.model import NP, NX
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.transcription import HermiteSimpson, _variable_bounds

_HS = HermiteSimpson()


NPT = NX * (NX + 1) // 2  # entries of a symmetric 7x7 matrix (upper triangle, row-major)
_IU = np.triu_indices(NX)


def _sym(v):
    """Symmetric 7x7 SX matrix from its NPT upper-triangle entries."""
    P = ca.SX.zeros(NX, NX)
    for k, (i, j) in enumerate(zip(*_IU, strict=False)):
        P[i, j] = v[k]
        P[j, i] = v[k]
    return P


def _triu(P):
    return ca.vertcat(*[P[i, j] for i, j in zip(*_IU, strict=False)])


def n_augmented(n_dir: int, riccati: bool = True) -> int:
    """Length of x_a: x, the Riccati matrix's upper triangle (when `riccati`), S_1..S_nd."""
    return NX + (NPT if riccati else 0) + NX * n_dir


@functools.cache
def frozen_dynamics(f: ca.Function, n_dir: int) -> ca.Function:
    """(x_a = [x, S_1..S_nd], u, p, C (19 n_d), K (7)) -> x_a' for frozen gains K(t)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", NP)
    S = ca.SX.sym("S", NX, n_dir)
    C = ca.SX.sym("C", NP, n_dir)
    K = ca.SX.sym("K", NX)
    xdot = f(x, u, p)
    A, B, F = ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(xdot, p)
    Sdot = (A - B @ K.T) @ S + F @ C
    return ca.Function(
        "rdip_f_frozen",
        [ca.vertcat(x, ca.vec(S)), u, p, ca.vec(C), K],
        [ca.vertcat(xdot, ca.vec(Sdot))],
    )


@functools.cache
def augmented_dynamics(f: ca.Function, n_dir: int, riccati: bool = True) -> ca.Function:
    """(x_a (n_augmented), u (1), p (19), C (19 n_d), D (7), q (7), r (1)) -> (x_a', K (7)).

    x_a = [x, triu(P~), S_1..S_nd] with P = D P~ D (D = diag: scaling, P spans 1e0..1e5).
    Without `riccati`, x_a = x (the plain transition, for the proximity refinement)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", NP)
    pt = ca.SX.sym("Pt", NPT if riccati else 0)
    S = ca.SX.sym("S", NX, n_dir)
    C = ca.SX.sym("C", NP, n_dir)
    D = ca.SX.sym("D", NX)
    q = ca.SX.sym("q", NX)
    r = ca.SX.sym("r", 1)
    xdot = f(x, u, p)
    if not riccati:
        return ca.Function("rdip_f_plain", [x, u, p, ca.vec(C), D, q, r], [xdot, ca.SX.zeros(NX)])
    A, B, F = ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(xdot, p)
    Dm = ca.diag(D)
    P = Dm @ _sym(pt) @ Dm
    K = (B.T @ P) / r  # (1, 7): u = u* - K dx, the continuous LQ gain
    Pdot = -(A.T @ P + P @ A - P @ B @ K + ca.diag(q))  # the DRE, forward in time
    Dinv = ca.diag(1.0 / D)
    Sdot = (A - B @ K) @ S + F @ C
    return ca.Function(
        "rdip_f_robust",
        [ca.vertcat(x, pt, ca.vec(S)), u, p, ca.vec(C), D, q, r],
        [ca.vertcat(xdot, _triu(Dinv @ Pdot @ Dinv), ca.vec(Sdot)), K.T],
    )


def riccati_guess(traj, params, t_points, H, D, q, r, f, substeps_per_ms: int = 2) -> np.ndarray:
    """P~ (len(t_points), 28) along `traj` by RK4 backwards from P(T) = H (the DRE of
    `augmented_dynamics`, with S absent), sampled at t_points: the NLP's starting point."""
    fa = augmented_dynamics(f, 0)
    pv = params.vector()
    T = traj.T
    n = int(np.ceil(T * 1e3 * substeps_per_ms))
    h = T / n
    tq = T - np.arange(n + 1) * h
    half = tq[:-1] - h / 2
    xs = {"i": traj.state(tq), "h": traj.state(half)}
    us = {"i": traj.input(tq), "h": traj.input(half)}
    Dinv = 1.0 / D
    z = (Dinv[:, None] * H * Dinv[None, :])[_IU]
    out = np.empty((n + 1, NPT))
    out[0] = z
    fmap = fa.map(1)

    def rate(z, x, u):
        xa = np.concatenate([x, z])
        return np.asarray(fmap(xa, u, pv, np.zeros(0), D, q, r)[0]).ravel()[NX:]

    for i in range(n):

        def rhs(z, s, i=i):
            if s == 0.0:
                return rate(z, xs["i"][i], us["i"][i])
            if s == 1.0:
                return rate(z, xs["i"][i + 1], us["i"][i + 1])
            return rate(z, xs["h"][i], us["h"][i])

        z = rk4(rhs, z, -h)
        out[i + 1] = z
    return np.column_stack([np.interp(t_points, tq[::-1], out[::-1, j]) for j in range(NPT)])


def _s_row(d: int, i: int = 0, riccati: bool = True) -> int:
    """Row of state i of S_d in x_a."""
    return NX + (NPT if riccati else 0) + NX * d + i


@dataclass(frozen=True)
class RobustSolution:
    """One robust NLP solve. t: (P,) point times [s]; xa: (P, 35 + 7 n_d) = [x, triu P~, S_d];
    u: (P,); `energy` the Simpson quadrature of u^2; `penalty` the rest of the cost."""

    n_segments: int
    n_dir: int
    t: np.ndarray
    xa: np.ndarray
    u: np.ndarray
    cost: float
    energy: float
    penalty: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    constraint_violation: float

    @property
    def x(self) -> np.ndarray:
        return self.xa[:, :NX]

    def S(self, d: int) -> np.ndarray:
        """(P, 7) sensitivity along direction d."""
        ric = self.xa.shape[1] == n_augmented(self.n_dir, True)
        return self.xa[:, _s_row(d, 0, ric) : _s_row(d + 1, 0, ric)]


@dataclass
class _RobustNLP:
    problem: dict
    energy_fn: ca.Function
    gain_fn: ca.Function
    solvers: dict


N_SCALARS = 7  # NLP parameters after p, C, D, q: r, level^2/3, w_max, w_path, w_pend, rho, h


@functools.cache
def _build(
    n_segments: int, n_dir: int, limited: tuple[int, ...], f: ca.Function, riccati: bool
) -> _RobustNLP:
    na = n_augmented(n_dir, riccati)
    P = 2 * n_segments + 1
    z = ca.MX.sym("z", P * (na + 1) + 1)
    n_par = NP * (1 + n_dir) + 2 * NX + N_SCALARS + 2 * NX * P
    par = ca.MX.sym("par", n_par)
    p = par[:NP]
    C = par[NP : NP * (1 + n_dir)]
    o = NP * (1 + n_dir)
    D, q = par[o : o + NX], par[o + NX : o + 2 * NX]
    r, var, w_max, w_path, w_pend, rho, h = (par[o + 2 * NX + i] for i in range(N_SCALARS))
    o += 2 * NX + N_SCALARS
    x_ref = ca.reshape(par[o : o + NX * P], NX, P)
    K_frozen = ca.reshape(par[o + NX * P :], NX, P)
    W = ca.reshape(z[:-1], na + 1, P)
    X, U, s = W[:na, :], W[na, :], z[-1]
    if riccati or not n_dir:
        fa = augmented_dynamics(f, n_dir, riccati).map(P, "serial")
        F, K = fa(X, U, *[ca.repmat(v, 1, P) for v in (p, C, D, q, r)])
    else:
        fa = frozen_dynamics(f, n_dir).map(P, "serial")
        F = fa(X, U, ca.repmat(p, 1, P), ca.repmat(C, 1, P), K_frozen)
        K = K_frozen
    if n_dir:
        th = [_s_row(d, 0, riccati) for d in range(n_dir)]
        pend = [_s_row(d, i, riccati) for d in range(n_dir) for i in (1, 2)]
        var_theta = var * ca.sum1(X[th, :] ** 2)  # (1, P)
        var_pend = var * ca.sumsqr(X[pend, -1])
    else:
        var_theta, var_pend = ca.MX.zeros(1, P), 0.0
    g_seg = _HS._segment_constraints(X, U, F, h, limited)
    g = ca.vertcat(ca.reshape(g_seg, -1, 1), (s - var_theta).T)
    energy = _HS._energy_quadrature(U, h)
    # Simpson's rule over each segment (knot, midpoint, knot), divided by T: the mean variance.
    simpson = np.full(P, 2.0)
    simpson[1::2], simpson[0], simpson[-1] = 4.0, 1.0, 1.0
    path = ca.dot(ca.DM(simpson / (6.0 * n_segments)), var_theta.T)
    near = ca.sumsqr(X[:NX, :] - x_ref) / P  # proximity to a reference (refinement only)
    cost = energy + w_max * s + w_path * path + w_pend * var_pend + rho * near
    return _RobustNLP(
        {"x": z, "p": par, "f": cost, "g": g},
        ca.Function("energy", [z, par], [energy]),
        ca.Function("gains", [z, par], [K.T]),
        {},
    )


def _solver(nlp: _RobustNLP, max_iter: int, exact_hessian: bool) -> ca.Function:
    if (max_iter, exact_hessian) not in nlp.solvers:
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter,
            "ipopt.tol": 1e-8,
            "ipopt.constr_viol_tol": 1e-10,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.bound_push": 1e-8,
            "ipopt.bound_frac": 1e-8,
            "expand": True,
        }
        if not exact_hessian:
            # The exact Hessian of the Riccati and sensitivity states is large (third
            # derivatives of the model); L-BFGS trades more iterations for cheap ones.
            opts["ipopt.hessian_approximation"] = "limited-memory"
        nlp.solvers[(max_iter, exact_hessian)] = ca.nlpsol("robust", "ipopt", nlp.problem, opts)
    return nlp.solvers[(max_iter, exact_hessian)]


@dataclass(frozen=True)
class RobustSetup:
    """What the robust NLP needs besides the problem. directions (19, n_d): unit parameter
    directions v_d of relative errors; q (7,), r, H (7, 7): the LQ tracking weights and the
    terminal Riccati matrix P(T) = H; D (7,) the Riccati scaling; weights (w_max, w_path,
    w_pend) [rad^2/s^3 per rad^2]; level: parameters uniform within +-level; rho [rad^2/s^3
    per (state unit)^2] and x_ref (P, 7): proximity to a reference (0 and None: none)."""

    directions: np.ndarray
    q: np.ndarray
    r: float
    H: np.ndarray
    D: np.ndarray
    weights: tuple[float, float, float]
    level: float
    backoff: float
    rho: float = 0.0
    x_ref: np.ndarray | None = None
    exact_hessian: bool = True
    K_frozen: np.ndarray | None = None


def solve_robust_nlp(
    problem: TransitionProblem,
    n_segments: int,
    guess: np.ndarray,
    guess_u: np.ndarray,
    setup: RobustSetup,
    max_iter: int = 500,
) -> RobustSolution:
    """Solve the robust NLP on N = n_segments Hermite-Simpson segments from guess (P, n_a) =
    [x, triu P~, S_d] and guess_u (P,) on the 2N+1 points. A guess of x alone (P, 7) poses
    the plain transition (no Riccati, no sensitivities; directions (19, 0)): energy plus the
    proximity term, the refinement that holds a robust shape on a finer mesh."""
    if problem.free_time:
        raise ValueError("robust feedforward is posed for a fixed duration T")
    n_dir = setup.directions.shape[1]
    riccati = setup.K_frozen is None and guess.shape[1] > NX
    na = n_augmented(n_dir, riccati)
    P = 2 * n_segments + 1
    T = problem.T
    t = np.linspace(0.0, T, P)
    limited = problem.limited_states()
    nlp = _build(n_segments, n_dir, limited, problem.f, riccati)
    pv = problem.params.vector()
    C = pv[:, None] * setup.directions
    var = setup.level**2 / 3.0
    theta = [_s_row(d, 0, riccati) for d in range(n_dir)]
    s0 = var * float(np.max(np.sum(guess[:, theta] ** 2, axis=1), initial=0.0))
    z0 = np.concatenate([np.column_stack([guess, guess_u]).ravel(), [s0]])
    # Bounds: the transcription's on x and u; S_d(0) = 0; P(T) = H; the rest free.
    lbx8, ubx8 = _variable_bounds(problem, P, backoff=setup.backoff)
    lb = np.full((P, na + 1), -np.inf)
    ub = np.full((P, na + 1), np.inf)
    lb8, ub8 = lbx8[:-1].reshape(P, NX + 1), ubx8[:-1].reshape(P, NX + 1)
    lb[:, :NX], ub[:, :NX], lb[:, na], ub[:, na] = lb8[:, :NX], ub8[:, :NX], lb8[:, NX], ub8[:, NX]
    lb[0, _s_row(0, 0, riccati) : na] = ub[0, _s_row(0, 0, riccati) : na] = 0.0
    if riccati:
        Dinv = 1.0 / setup.D
        lb[-1, NX : NX + NPT] = ub[-1, NX : NX + NPT] = (Dinv[:, None] * setup.H * Dinv)[_IU]
    lbx = np.append(lb.ravel(), 0.0)
    ubx = np.append(ub.ravel(), np.inf)
    lo, hi = problem.state_bounds(setup.backoff)
    ilo, ihi = _HS.interior_bounds(lo, hi, problem.limits.u_max * (1 - setup.backoff), limited)
    seg_lo = np.concatenate([np.zeros(2 * na), ilo])
    seg_hi = np.concatenate([np.zeros(2 * na), ihi])
    lbg = np.concatenate([np.tile(seg_lo, n_segments), np.zeros(P)])
    ubg = np.concatenate([np.tile(seg_hi, n_segments), np.full(P, np.inf)])
    x_ref = setup.x_ref if setup.x_ref is not None else np.zeros((P, NX))
    par = np.concatenate(
        [
            pv,
            C.T.ravel(),
            setup.D,
            setup.q,
            [setup.r, var, *setup.weights, setup.rho, T / n_segments],
            x_ref.ravel(),
            (setup.K_frozen if setup.K_frozen is not None else np.zeros((P, NX))).ravel(),
        ]
    )
    solver = _solver(nlp, max_iter, setup.exact_hessian or not riccati)
    t0 = time.perf_counter()
    sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=par)
    elapsed = time.perf_counter() - t0
    stats = solver.stats()
    z = np.asarray(sol["x"]).ravel()
    W = z[:-1].reshape(P, na + 1)
    energy = float(nlp.energy_fn(z, par))
    cost = float(sol["f"])
    g = np.asarray(sol["g"]).ravel()
    viol = float(max(np.max(lbg - g, initial=0.0), np.max(g - ubg, initial=0.0)))
    return RobustSolution(
        n_segments,
        n_dir,
        t,
        W[:, :na],
        W[:, na],
        cost,
        energy,
        cost - energy,
        str(stats["return_status"]),
        bool(stats["success"]),
        int(stats["iter_count"]),
        elapsed,
        viol,
    )
