"""Independent SymPy derivation of the pendulum equations (docs/reference/model.md), checked against
the package's model.

The Lagrangian is built here from the geometry alone, without using any of the package's h-terms:
world positions of both centres of mass with theta(t), alpha(t), beta(t) functions of time,
differentiated in time; body angular velocities from R^T dR/dt of the body rotation matrices
Rz(theta) Rx(-alpha) and Rz(theta) Rx(-(alpha + beta)); inertia tensors
[[Ixx, 0, Ixz], [0, Iyy, 0], [Ixz, 0, Izz]] about each CoM in body axes (Table 1 values as they
stand). With theta prescribed (theta_ddot = u) the Euler-Lagrange equations for alpha and beta,
with viscous joint friction, are solved for the pendulum accelerations and compared with
`rdip.dynamics`, `rdip.mass_matrix_form` and the package's energy split. The paper's printed d2
(sin(2a+2b) in place of sin(2a+b) in the last bracket) is shown not to match the derivation.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp

import rdip
from rdip.core.errors import ParamsError
from rdip.core.model import h_terms, symbolic

PARAM_NAMES = rdip.Params.names()
TOL = 1e-10
ACC_FLOOR = 1.0  # rad/s^2: floor of the reference-acceleration norm in relative errors
ENERGY_FLOOR = 1e-3  # J: floor of the energy scale in relative errors
N_DEFAULT = 800  # random states with the default parameters
N_SETS, N_PER_SET = 20, 10  # random perturbed parameter sets x states each (200 states)


# ---- the derivation --------------------------------------------------------------------------


def _rz(q):
    return sp.Matrix([[sp.cos(q), -sp.sin(q), 0], [sp.sin(q), sp.cos(q), 0], [0, 0, 1]])


def _rx(q):
    return sp.Matrix([[1, 0, 0], [0, sp.cos(q), -sp.sin(q)], [0, sp.sin(q), sp.cos(q)]])


def _derive() -> SimpleNamespace:
    P = sp.symbols(" ".join(PARAM_NAMES), real=True)
    prm = dict(zip(PARAM_NAMES, P, strict=True))
    t = sp.Symbol("t", real=True)
    th_t, a_t, b_t = (sp.Function(n, real=True)(t) for n in ("theta", "alpha", "beta"))
    th, a, b, thd, ad, bd, u, add, bdd = sp.symbols(
        "theta alpha beta theta_dot alpha_dot beta_dot u alpha_ddot beta_ddot", real=True
    )
    first = {th_t.diff(t): thd, a_t.diff(t): ad, b_t.diff(t): bd}
    zeroth = {th_t: th, a_t: a, b_t: b}

    def to_symbols(e):
        return e.subs(first).subs(zeroth)

    def tidy(e):
        return sp.trigsimp(sp.expand(e))

    l1, l2, L1, R1, r1, r2 = (prm[k] for k in ("l1", "l2", "L1", "R1", "r1", "r2"))
    com_arm = (
        sp.Matrix([r1, l1 * sp.sin(a_t), l1 * sp.cos(a_t)]),
        sp.Matrix(
            [
                R1 + r2,
                L1 * sp.sin(a_t) + l2 * sp.sin(a_t + b_t),
                L1 * sp.cos(a_t) + l2 * sp.cos(a_t + b_t),
            ]
        ),
    )
    body_angle = (a_t, a_t + b_t)
    T = sp.Integer(0)
    V = sp.Integer(0)
    omega_checks = []
    for k in (0, 1):
        s = str(k + 1)
        m = prm["M" + s]
        # Translational part: differentiate the WORLD position (theta a function of time). The
        # speed is then expressed in arm axes (a rotation, norm-preserving) only so that
        # sin^2 + cos^2 of theta cancels; theta must then have disappeared.
        p_world = _rz(th_t) * com_arm[k]
        v_world = to_symbols(p_world.diff(t))
        v_arm = (_rz(th).T * v_world).applyfunc(tidy)
        assert th not in v_arm.free_symbols
        # Rotational part: body angular velocity (body axes) from R^T dR/dt.
        R = _rz(th_t) * _rx(-body_angle[k])
        W = to_symbols(R.T * R.diff(t)).applyfunc(tidy)
        omega = sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])
        # The brief's statement of the same thing: (theta_dot about world z) + (-phi_dot about
        # arm x), expressed in body axes, phi = alpha (resp. alpha + beta).
        phi, phid = to_symbols(body_angle[k]), to_symbols(body_angle[k].diff(t))
        omega_brief = _rx(-phi).T * sp.Matrix([-phid, 0, thd])
        omega_checks.append((W + W.T, omega - omega_brief))
        inertia = sp.Matrix(
            [
                [prm["Ixx" + s], 0, prm["Ixz" + s]],
                [0, prm["Iyy" + s], 0],
                [prm["Ixz" + s], 0, prm["Izz" + s]],
            ]
        )
        T += sp.Rational(1, 2) * m * (v_arm.T * v_arm)[0]
        T += sp.Rational(1, 2) * (omega.T * inertia * omega)[0]
        V += prm["g"] * m * to_symbols(p_world[2])
    T = sp.expand(T)
    V = sp.expand(V)
    Lag = T - V

    # Euler-Lagrange for alpha, beta; theta prescribed with theta_ddot = u. d/dt by the chain rule
    # over (alpha, beta, theta_dot, alpha_dot, beta_dot) (L does not depend on theta itself).
    xs = (a, b, thd, ad, bd)
    xs_dot = (ad, bd, u, add, bdd)
    assert th not in Lag.free_symbols
    eqs = []
    for q, qd, c in ((a, ad, prm["c1"]), (b, bd, prm["c2"])):
        p_q = sp.diff(Lag, qd)
        dpdt = sum(sp.diff(p_q, x) * xd for x, xd in zip(xs, xs_dot, strict=True))
        eqs.append(sp.expand(dpdt - sp.diff(Lag, q) + c * qd))  # = -(generalised friction)
    E = sp.Matrix(eqs)
    M = E.jacobian([add, bdd])
    n = E.diff(u)
    d = E.subs({add: 0, bdd: 0, u: 0})
    assert sp.expand(E - (M * sp.Matrix([add, bdd]) + n * u + d)) == sp.zeros(2, 1)
    acc = M.LUsolve(-(n * u + d))

    # Energy split by powers of theta_dot.
    T0 = T.subs({ad: 0, bd: 0})
    T2 = T.subs(thd, 0)
    T1 = sp.expand(T - T0 - T2)

    args = [a, b, thd, ad, bd, u, *P]
    lam = lambda exprs: sp.lambdify(args, list(exprs), modules="numpy", cse=True)  # noqa: E731
    return SimpleNamespace(
        P=P,
        prm=prm,
        a=a,
        b=b,
        thd=thd,
        ad=ad,
        bd=bd,
        u=u,
        T=T,
        V=V,
        T0=T0,
        T1=T1,
        T2=T2,
        M=M,
        n=n,
        d=d,
        omega_checks=omega_checks,
        f_acc=lam(acc),
        f_mnd=lam([*M, *n, *d]),
        f_energy=lam([T, V, T2, T1, T0]),
    )


@pytest.fixture(scope="module")
def der() -> SimpleNamespace:
    return _derive()


# ---- helpers ---------------------------------------------------------------------------------


def _evaluate(fun, x: np.ndarray, u: np.ndarray, pvec: np.ndarray) -> np.ndarray:
    """Evaluate a lambdified list at states x (N, 7), inputs u (N,), parameters pvec (19,) or
    (N, 19). Returns (len(list), N)."""
    n = x.shape[0]
    pv = np.broadcast_to(pvec, (n, len(PARAM_NAMES)))
    out = fun(x[:, 1], x[:, 2], x[:, 3], x[:, 4], x[:, 5], u, *pv.T)
    return np.stack([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in out])


def _random_states(rng: np.random.Generator, n: int, thd_zero: bool = False) -> tuple:
    x = np.empty((n, 7))
    x[:, 0] = rng.uniform(-3 * np.pi, 3 * np.pi, n)  # theta (irrelevant to the dynamics)
    x[:, 1:3] = rng.uniform(-2 * np.pi, 2 * np.pi, (n, 2))  # alpha, beta: two full turns
    x[:, 3:6] = rng.uniform(-10.0, 10.0, (n, 3))  # rates
    x[:, 6] = rng.uniform(-5.0, 5.0, n)
    if thd_zero:
        x[:, 3] = 0.0
    u = rng.uniform(-70.0, 70.0, n)
    return x, u


def _random_params(rng: np.random.Generator) -> rdip.Params:
    """Every field of Params() scaled by a factor in [0.7, 1.3]; the friction coefficients in
    addition by 10^[0, 4] so that the friction terms weigh in at the tolerance. Draws that violate
    the inertia-tensor checks (Table 1's pendulum 1 is within 6e-4 of the triangle inequality)
    are rejected and redrawn."""
    base = rdip.Params()
    while True:
        changes = {k: v * rng.uniform(0.7, 1.3) for k, v in base.as_dict().items()}
        for c in ("c1", "c2"):
            changes[c] *= 10.0 ** rng.uniform(0.0, 4.0)
        try:
            return base.replace(**changes)
        except ParamsError:
            continue


def _case_sets(rng: np.random.Generator, thd_zero: bool = False):
    """(params, x, u) triples: N_DEFAULT states at Params(), then N_SETS perturbed sets."""
    x, u = _random_states(rng, N_DEFAULT, thd_zero)
    cases = [(rdip.Params(), x, u)]
    for _ in range(N_SETS):
        x, u = _random_states(rng, N_PER_SET, thd_zero)
        cases.append((_random_params(rng), x, u))
    return cases


def _rel(diff: np.ndarray, ref: np.ndarray, floor: float) -> np.ndarray:
    """Per-state relative error ||diff|| / max(||ref||, floor) over axis 0."""
    return np.linalg.norm(diff, axis=0) / np.maximum(np.linalg.norm(ref, axis=0), floor)


def _misprinted_acc(x: np.ndarray, u: float, params: rdip.Params) -> np.ndarray:
    """Pendulum accelerations with the paper's PRINTED d2: the package's (M, n, d) with
    d2 -> d2 - thd^2 h4/2 (sin(2a+2b) - sin(2a+b))."""
    M, n, d = rdip.mass_matrix_form(x, params)
    a, b, thd = x[1], x[2], x[3]
    h4 = h_terms(params.vector())["h4"]
    d = d.copy()
    d[1] -= thd**2 * h4 / 2 * (np.sin(2 * a + 2 * b) - np.sin(2 * a + b))
    return np.linalg.solve(M, -(n * u + d))


# ---- tests -----------------------------------------------------------------------------------


def test_angular_velocity_formula(der):
    """R^T dR/dt is skew and its axial vector equals the brief's (theta_dot z - phi_dot x_arm)."""
    for skew_sum, diff in der.omega_checks:
        assert skew_sum.applyfunc(sp.simplify) == sp.zeros(3, 3)
        assert diff.applyfunc(sp.simplify) == sp.zeros(3, 1)


def _zero_trig(e) -> bool:
    """Exact zero test of a trig polynomial: expand all angles, eliminate cos^2."""
    e = sp.expand(sp.expand_trig(e))
    a, b = sp.Symbol("alpha", real=True), sp.Symbol("beta", real=True)
    e = sp.expand(e.subs({sp.cos(a) ** 2: 1 - sp.sin(a) ** 2, sp.cos(b) ** 2: 1 - sp.sin(b) ** 2}))
    return e == 0


def _spec_terms(der, printed_d2: bool = False):
    """The paper's mass-matrix form (with the corrected d2, docs/reference/model.md) as SymPy expressions of the raw parameters."""
    q = SimpleNamespace(**der.prm)
    h = {  # written out from the paper's equations, not taken from the package
        "h1": q.M1 * q.l1 * q.r1 + q.M2 * q.L1 * (q.R1 + q.r2) - q.Ixz1,
        "h2": q.M2 * q.l2 * (q.R1 + q.r2) - q.Ixz2,
        "h3": q.Ixx1 + q.M1 * q.l1**2 + q.M2 * q.L1**2,
        "h4": q.M2 * q.L1 * q.l2,
        "h5": q.g * (q.M1 * q.l1 + q.M2 * q.L1),
        "h6": q.Ixx2 + q.M2 * q.l2**2,
        "h7": q.M2 * q.g * q.l2,
        "h8": q.M1 * q.l1**2 + q.M2 * q.L1**2 + q.Iyy1 - q.Izz1,
        "h9": q.M2 * q.l2**2 + q.Iyy2 - q.Izz2,
        "c1": q.c1,
        "c2": q.c2,
    }
    a, b, thd, ad, bd = der.a, der.b, der.thd, der.ad, der.bd
    S, C = sp.sin, sp.cos
    M = sp.Matrix(
        [
            [h["h3"] + h["h6"] + 2 * h["h4"] * C(b), h["h6"] + h["h4"] * C(b)],
            [h["h6"] + h["h4"] * C(b), h["h6"]],
        ]
    )
    n = sp.Matrix([h["h1"] * C(a) + h["h2"] * C(a + b), h["h2"] * C(a + b)])
    d1 = (
        -h["h4"] * S(b) * (2 * ad * bd + bd**2)
        - h["h5"] * S(a)
        - h["h7"] * S(a + b)
        + h["c1"] * ad
        - thd**2
        * (h["h8"] / 2 * S(2 * a) + h["h4"] * S(2 * a + b) + h["h9"] / 2 * S(2 * a + 2 * b))
    )
    inner = S(2 * a + 2 * b) if printed_d2 else S(2 * a + b)
    d2 = (
        h["h4"] * S(b) * ad**2
        - h["h7"] * S(a + b)
        + h["c2"] * bd
        - thd**2 * (h["h9"] / 2 * S(2 * a + 2 * b) + h["h4"] / 2 * (inner - S(b)))
    )
    return M, n, sp.Matrix([d1, d2])


def test_spec_formulas_equal_derivation_exactly(der):
    """Symbolic identity: the derived (M, n, d) equal the paper's formulas with the corrected d2 (h-terms in raw
    parameters), and the paper's printed d2 is NOT identical to the derived d2."""
    M, n, d = _spec_terms(der)
    for derived, spec in ((der.M, M), (der.n, n), (der.d, d)):
        for e in derived - spec:
            assert _zero_trig(e)
    _, _, d_printed = _spec_terms(der, printed_d2=True)
    assert _zero_trig(der.d[0] - d_printed[0])
    assert not _zero_trig(der.d[1] - d_printed[1])
    # The discrepancy is exactly the theta_dot^2 h4/2 (sin(2a+2b) - sin(2a+b)) swap.
    h4 = der.prm["M2"] * der.prm["L1"] * der.prm["l2"]
    a, b = der.a, der.b
    swap = -(der.thd**2) * h4 / 2 * (sp.sin(2 * a + 2 * b) - sp.sin(2 * a + b))
    assert _zero_trig(d_printed[1] - der.d[1] - swap)


def test_dynamics_matches_derivation(der):
    """rdip.dynamics vs the SymPy accelerations at 1,000 random states/inputs, 200 of them with
    perturbed parameter sets: relative error (to the reference norm, floor 1 rad/s^2) < 1e-10."""
    rng = np.random.default_rng(20240611)
    worst = 0.0
    count = 0
    for params, x, u in _case_sets(rng):
        ref = _evaluate(der.f_acc, x, u, params.vector())
        xdot = rdip.dynamics(x, u, params)
        assert xdot.shape == x.shape
        np.testing.assert_array_equal(xdot[:, 0:3], x[:, 3:6])
        np.testing.assert_array_equal(xdot[:, 3], u)
        np.testing.assert_array_equal(xdot[:, 6], x[:, 0])
        rel = _rel(xdot[:, 4:6].T - ref, ref, ACC_FLOOR)
        worst = max(worst, float(rel.max()))
        count += x.shape[0]
        # Single-state call path agrees with the batched one.
        np.testing.assert_allclose(rdip.dynamics(x[0], u[0], params), xdot[0], rtol=1e-14, atol=0)
    assert count == 1000
    print(f"max relative acceleration error vs SymPy: {worst:.3e}")
    assert worst < TOL


def test_mass_matrix_form_matches_derivation(der):
    """(M, n, d) from rdip.mass_matrix_form equal the SymPy ones term by term (each of the 8
    entries, relative to that entry's scale over the sample)."""
    rng = np.random.default_rng(7)
    worst = np.zeros(8)
    for params, x, u in _case_sets(rng)[:6]:  # default set (800) + 5 perturbed sets
        ref = _evaluate(der.f_mnd, x, u, params.vector())
        got = np.empty_like(ref)
        for i in range(x.shape[0]):
            M, n, d = rdip.mass_matrix_form(x[i], params)
            assert M.shape == (2, 2) and n.shape == (2,) and d.shape == (2,)
            got[:, i] = [*M.ravel(), *n, *d]  # M row-major, like SymPy's Matrix iteration
        scale = np.maximum(np.abs(ref).max(axis=1, keepdims=True), 1e-300)
        worst = np.maximum(worst, (np.abs(got - ref) / scale).max(axis=1))
    print(
        "term-by-term max rel. error (m11 m12 m21 m22 n1 n2 d1 d2):",
        " ".join(f"{w:.1e}" for w in worst),
    )
    assert np.all(worst < TOL)


def test_printed_d2_does_not_match_derivation(der):
    """The paper's printed d2 gives accelerations off by > 1e-3 relative whenever the arm turns,
    while it agrees with the derivation when theta_dot = 0 (the swapped term is ~ theta_dot^2)."""
    rng = np.random.default_rng(99)
    params = rdip.Params()
    n = 200
    x, u = _random_states(rng, n)
    x[:, 3] = rng.choice([-1.0, 1.0], n) * rng.uniform(2.0, 10.0, n)  # |theta_dot| in [2, 10]
    ref = _evaluate(der.f_acc, x, u, params.vector())
    corrected = np.array([np.linalg.solve(*_mnd_system(x[i], u[i], params)) for i in range(n)]).T
    misprint = np.array([_misprinted_acc(x[i], u[i], params) for i in range(n)]).T
    rel_ok = _rel(corrected - ref, ref, ACC_FLOOR)
    rel_bad = _rel(misprint - ref, ref, ACC_FLOOR)
    print(
        f"misprinted d2, |thd| in [2,10]: rel. error median {np.median(rel_bad):.3e}, "
        f"max {rel_bad.max():.3e}, min {rel_bad.min():.3e}; corrected max {rel_ok.max():.1e}"
    )
    assert rel_ok.max() < TOL
    assert np.median(rel_bad) > 1e-3
    assert np.mean(rel_bad > 1e-3) > 0.9
    assert rel_bad.max() > 1e-2
    # theta_dot = 0: the misprint is invisible.
    x[:, 3] = 0.0
    ref0 = _evaluate(der.f_acc, x, u, params.vector())
    misprint0 = np.array([_misprinted_acc(x[i], u[i], params) for i in range(n)]).T
    rel0 = _rel(misprint0 - ref0, ref0, ACC_FLOOR)
    print(f"misprinted d2 at thd = 0: max rel. error {rel0.max():.1e}")
    assert rel0.max() < TOL


def _mnd_system(x, u, params):
    M, n, d = rdip.mass_matrix_form(x, params)
    return M, -(n * u + d)


def test_energy_terms_match_derivation(der):
    """Package T (= T2 + T1 + T0), V and each of T2, T1, T0 vs SymPy's kinetic/potential energy,
    relative to T + |V| (floor 1e-3 J), < 1e-10; rdip.energy equals T + V and
    rdip.jacobi_integral equals T2 - T0 + V."""
    rng = np.random.default_rng(12345)
    sym = symbolic()
    worst = np.zeros(5)
    for params, x, u in _case_sets(rng):
        p = params.vector()
        T, V, T2, T1, T0 = _evaluate(der.f_energy, x, u, p)
        scale = np.maximum(T + np.abs(V), ENERGY_FLOOR)
        E, pT2, pT1, pT0, pV = (np.asarray(v).ravel() for v in sym.energy(x.T, p))
        pT = pT2 + pT1 + pT0
        for j, (got, ref) in enumerate(((pT, T), (pV, V), (pT2, T2), (pT1, T1), (pT0, T0))):
            worst[j] = max(worst[j], float((np.abs(got - ref) / scale).max()))
        e_api = rdip.energy(x, params)
        assert np.max(np.abs(e_api - (T + V)) / scale) < TOL
        jac = rdip.jacobi_integral(x, params)
        assert np.max(np.abs(jac - (T2 - T0 + V)) / scale) < TOL
        assert np.max(np.abs(E - (pT + pV)) / scale) < 1e-14
        assert np.all(T2 >= 0) and np.all(T0 >= 0)
    print("energy max rel. error (T V T2 T1 T0):", " ".join(f"{w:.1e}" for w in worst))
    assert np.all(worst < TOL)
    # Scalar call path.
    x0 = np.array([0.1, 0.4, -0.3, 2.0, 1.0, -1.5, 0.0])
    T, V, *_ = _evaluate(der.f_energy, x0[None, :], np.zeros(1), rdip.Params().vector())
    assert isinstance(rdip.energy(x0), float)
    assert abs(rdip.energy(x0) - (T[0] + V[0])) < TOL * (T[0] + abs(V[0]))
