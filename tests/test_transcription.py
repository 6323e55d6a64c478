"""The two collocation transcriptions on a problem with a known answer.

A double integrator theta'' = u (int_theta' = theta, the pendulum states frozen) moved from rest at
0 to rest at d in a fixed time T, minimising integral u^2. Posed through the pluggable `dynamics`
of `TransitionProblem`, with int_theta(T) fixed to d T / 2 (the integral of the optimal cubic, so
the extra end condition leaves the optimum unchanged). The analytic optimum:

    theta(t) = d (3 s^2 - 2 s^3),  s = t / T,   u*(t) = 6 d / T^2 (1 - 2 s),   J = 12 d^2 / T^3.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from rdip.core.equilibria import equilibrium_by_name
from rdip.core.model import NP, NX
from rdip.core.params import Params
from rdip.feedforward.catalogue import Limits, Transition, load_catalogue
from rdip.feedforward.guesses import straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.transcription import HermiteSimpson, Trapezoidal

D, T = 0.8, 1.7  # move [rad], duration [s]
J_STAR = 12 * D**2 / T**3
U_PEAK = 6 * D / T**2  # |u*| at both ends
WIDE = Limits(theta_max=100.0, theta_dot_max=100.0, u_max=1000.0)


def theta_star(t):
    s = np.asarray(t) / T
    return D * (3 * s**2 - 2 * s**3)


def theta_dot_star(t):
    s = np.asarray(t) / T
    return 6 * D / T * (s - s**2)


def int_theta_star(t):
    s = np.asarray(t) / T
    return D * T * (s**3 - s**4 / 2)


def u_star(t):
    return U_PEAK * (1 - 2 * np.asarray(t) / T)


@pytest.fixture(scope="module")
def double_integrator() -> ca.Function:
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u")
    p = ca.SX.sym("p", NP)  # unused, but part of the signature the transcriptions call
    return ca.Function(
        "double_integrator",
        [x, u, p],
        [ca.vertcat(x[3], 0, 0, u, 0, 0, x[0])],
        ["x", "u", "p"],
        ["xdot"],
    )


def make_problem(f: ca.Function, limits: Limits = WIDE) -> TransitionProblem:
    xT = np.array([D, 0.0, 0.0, 0.0, 0.0, 0.0, D * T / 2])
    tr = Transition(
        number=1,
        start=equilibrium_by_name("EP0"),
        end=equilibrium_by_name("EP3"),
        x0=np.zeros(NX),
        xT=xT,
        T=T,
        limits=limits,
    )
    return TransitionProblem(tr, dynamics=f)


# Mesh sizes are chosen outside the ones where IPOPT fails on this degenerate problem (see
# `test_degenerate_problem_solves_on_every_mesh`): HS N in {3, 5, 6, 7}, trapezoidal N in 11..17.


def solve(tr, problem, N, **kw):
    sol = tr.solve(problem, N, straight_line(problem, tr, N), **kw)
    assert sol.success, sol.status
    return sol


def test_the_problem_uses_the_pluggable_dynamics(double_integrator):
    problem = make_problem(double_integrator)
    assert NP == len(Params.names()) == 21  # the paper's 19 and the Coulomb frictions
    assert double_integrator.size_in(2) == (NP, 1)
    assert problem.f is double_integrator
    assert TransitionProblem(problem.transition).f is not double_integrator
    # The NLP is built from the given function: its defects are those of theta'' = u.
    nlp = HermiteSimpson().nlp(3, problem.limited_states(), problem.f)
    g = ca.Function("g", [nlp.problem["x"], nlp.problem["p"]], [nlp.problem["g"]])
    P = HermiteSimpson().n_points(3)
    w = np.zeros((P, NX + 1))
    w[:, NX] = 1.0  # u = 1 everywhere, all states zero: theta_dot defect = -h, the rest zero
    z = np.concatenate([w.ravel(), [T]])
    rows = np.asarray(g(z, np.zeros(NP + 2))).ravel().reshape(3, -1)
    simpson = rows[:, :NX]
    np.testing.assert_allclose(simpson[:, 3], -T / 3, rtol=1e-14)
    np.testing.assert_allclose(np.delete(simpson, 3, axis=1), 0.0, atol=1e-15)


# ---- Hermite-Simpson: exact ---------------------------------------------------------------------


@pytest.mark.parametrize("N", [2, 4, 12, 40])
def test_hermite_simpson_is_exact_on_the_double_integrator(double_integrator, N):
    """HS represents x by cubics and u by quadratics, and Simpson's rule integrates cubics
    exactly: the true optimum (theta cubic, u linear, u^2 quadratic) satisfies every defect
    and the Simpson quadrature of u^2 is exact, so the NLP's optimum is the analytic one at any
    N. The one exception is int_theta, a quartic: at the knots it is exact (Simpson on the cubic
    theta), at the midpoints the Hermite condition gives the cubic interpolant of the quartic,
    which misses by -int_theta'''' h^4 / 384 = + d h^4 / (32 T^3)."""
    problem = make_problem(double_integrator)
    sol = solve(HermiteSimpson(), problem, N)
    t = sol.t_points
    h = T / N
    assert sol.energy == pytest.approx(J_STAR, rel=1e-8)
    assert sol.cost == pytest.approx(sol.energy, rel=1e-12)  # w_E = 1, w_T = 0
    assert np.max(np.abs(sol.x[:, 0] - theta_star(t))) < 1e-9
    assert np.max(np.abs(sol.x[:, 3] - theta_dot_star(t))) < 1e-9
    assert np.max(np.abs(sol.u - u_star(t))) < 1e-8 * U_PEAK
    assert np.max(np.abs(sol.x[::2, 6] - int_theta_star(t[::2]))) < 1e-9
    mid_miss = sol.x[1::2, 6] - int_theta_star(t[1::2])
    np.testing.assert_allclose(mid_miss, D * h**4 / (32 * T**3), rtol=1e-6, atol=1e-12)
    # The frozen pendulum states stay at zero.
    assert np.max(np.abs(sol.x[:, [1, 2, 4, 5]])) < 1e-12
    assert sol.active == ()


# ---- trapezoidal: second order ------------------------------------------------------------------


def trapezoidal_kkt(N: int) -> tuple[np.ndarray, float]:
    """The trapezoidal NLP of this problem, solved independently: it is an equality-constrained
    QP (linear defects, quadratic trapezoid-rule cost), so its KKT system gives the answer.
    Returns the knots (N+1, 4) = (theta, theta_dot, int_theta, u) and the cost."""
    h, P = T / N, N + 1
    n = 4 * P
    rows, rhs = [], []

    def eq(coefs, value):
        row = np.zeros(n)
        for (k, j), c in coefs:
            row[4 * k + j] += c
        rows.append(row)
        rhs.append(value)

    for j, (a, b) in enumerate([(0.0, D), (0.0, 0.0), (0.0, D * T / 2)]):
        eq([((0, j), 1.0)], a)
        eq([((N, j), 1.0)], b)
    for k in range(N):
        # theta_dot' = u, theta' = theta_dot, int_theta' = theta, each by the trapezoid rule
        for j, src in ((1, 3), (0, 1), (2, 0)):
            eq([((k + 1, j), 1.0), ((k, j), -1.0), ((k, src), -h / 2), ((k + 1, src), -h / 2)], 0)
    A, b = np.array(rows), np.array(rhs)
    w = np.full(P, h)
    w[[0, -1]] = h / 2
    H = np.zeros((n, n))
    H[3::4, 3::4] = np.diag(w)
    m = len(b)
    K = np.block([[2 * H, A.T], [A, np.zeros((m, m))]])
    z = np.linalg.solve(K, np.concatenate([np.zeros(n), b]))[:n].reshape(P, 4)
    return z, float(z[:, 3] @ (w * z[:, 3]))


def trapezoidal_cost(N: int) -> float:
    """Closed form of the trapezoidal NLP's optimal cost. The trapezoid rule is not exact for
    theta' = theta_dot (theta_dot is quadratic in the true solution; the trapezoidal interpolant
    of x is only quadratic), so the discrete optimum is not the analytic one, even though u* is
    linear: J_N = J N^3 / (N^3 - 4 N + 3) = J (1 + 4/N^2 + O(N^-3)). Found by solving the QP
    symbolically; `test_trapezoidal_closed_form_matches_the_kkt_solution` checks it."""
    return J_STAR * N**3 / (N**3 - 4 * N + 3)


@pytest.mark.parametrize("N", [2, 3, 7, 16, 50, 101])
def test_trapezoidal_closed_form_matches_the_kkt_solution(N):
    assert trapezoidal_kkt(N)[1] == pytest.approx(trapezoidal_cost(N), rel=1e-11)


@pytest.mark.parametrize("N", [4, 10, 20, 40])
def test_trapezoidal_solves_its_nlp_exactly(double_integrator, N):
    problem = make_problem(double_integrator)
    sol = solve(Trapezoidal(), problem, N)
    knots, J_kkt = trapezoidal_kkt(N)
    assert sol.energy == pytest.approx(trapezoidal_cost(N), rel=1e-8)
    assert sol.energy == pytest.approx(J_kkt, rel=1e-8)
    for col, idx in ((0, 0), (1, 3), (2, 6)):
        np.testing.assert_allclose(sol.x[:, idx], knots[:, col], atol=1e-9)
    np.testing.assert_allclose(sol.u, knots[:, 3], atol=1e-8)
    # The discrete optimum costs more than the continuous one, by about 4 / N^2.
    rel_err = sol.energy / J_STAR - 1
    assert rel_err > 0
    assert rel_err == pytest.approx(4 / N**2, rel=1.2 / N + 0.05)


def test_trapezoidal_converges_at_second_order(double_integrator):
    """Cost, knot states and the interior inputs converge as N^-2; u at the two end knots only
    as N^-1 (the trapezoidal optimum's u has a boundary defect of about -u*(0) / N)."""
    problem = make_problem(double_integrator)
    errs = {}
    for N in (20, 40, 80):
        sol = solve(Trapezoidal(), problem, N)
        t = sol.t_points
        du = sol.u - u_star(t)
        errs[N] = (
            sol.energy / J_STAR - 1,
            np.max(np.abs(sol.x[:, 0] - theta_star(t))),
            np.max(np.abs(sol.x[:, 3] - theta_dot_star(t))),
            np.max(np.abs(du[1:-1])),
        )
        # The interior inputs lie on one straight line (second differences vanish).
        assert np.max(np.abs(np.diff(sol.u[1:-1], 2))) < 1e-9
        # u at the ends: about -+ u*(0) / N off (measured: 0.82, 0.90, 0.95 of it).
        assert du[0] * N / U_PEAK == pytest.approx(-1.0, abs=0.2)
        assert du[-1] * N / U_PEAK == pytest.approx(1.0, abs=0.2)
    for a, b in ((20, 40), (40, 80)):
        ratios = np.array(errs[a][:4]) / np.array(errs[b][:4])
        np.testing.assert_allclose(ratios, 4.0, rtol=0.12)


# ---- limits, boundary conditions, layout --------------------------------------------------------


def saturated_optimum(u_max: float) -> float:
    """The analytic optimum with |u| <= u_max < 6 d / T^2: u = clip(k (1 - 2 t / T)), odd about
    T/2 (so theta_dot(T) = 0 and int_theta(T) = d T / 2 hold by symmetry), k from theta(T) = d.
    Returns its cost."""

    def u(t, k):
        return np.clip(k * (1 - 2 * t / T), -u_max, u_max)

    def kinks(k):
        return [T / 2 * (1 - u_max / k), T / 2 * (1 + u_max / k)]

    k = brentq(
        lambda k: quad(lambda t: (T - t) * u(t, k), 0, T, points=kinks(k))[0] - D,
        u_max * (1 + 1e-9),
        100 * u_max,
        xtol=1e-14,
    )
    return quad(lambda t: u(t, k) ** 2, 0, T, points=kinks(k), epsabs=1e-14, epsrel=1e-13)[0]


@pytest.mark.parametrize(
    ("tr", "N", "rel"), [(HermiteSimpson(), 40, 1e-5), (Trapezoidal(), 40, 4e-3)]
)
def test_an_active_input_limit_is_reported_and_raises_the_cost(double_integrator, tr, N, rel):
    u_max = 0.8 * U_PEAK
    problem = make_problem(double_integrator, Limits(100.0, 100.0, u_max))
    sol = solve(tr, problem, N, backoff=0.0)
    assert any(a.startswith("u (") for a in sol.active), sol.active
    assert not any(a.startswith(("theta", "theta_dot")) for a in sol.active)
    assert np.max(np.abs(sol.u)) == pytest.approx(u_max, rel=1e-7)
    J_sat = saturated_optimum(u_max)
    assert J_sat > 1.01 * J_STAR  # the limit costs 1.49 %
    assert sol.energy > 1.01 * J_STAR
    # Measured: HS N=40 within 2e-6 of the saturated optimum, trapezoidal N=40 within 2.3e-3
    # (the kink in u* is not representable by either interpolant).
    assert sol.energy == pytest.approx(J_sat, rel=rel)
    # With the default back-off the limit is imposed tightened by that fraction.
    tight = solve(tr, problem, N, backoff=1e-3)
    assert np.max(np.abs(tight.u)) == pytest.approx(u_max * (1 - 1e-3), rel=1e-7)
    assert tight.energy > sol.energy


@pytest.mark.parametrize("tr", [Trapezoidal(), HermiteSimpson()], ids=lambda t: t.name)
def test_boundary_conditions_hold_exactly(double_integrator, tr):
    problem = make_problem(double_integrator)
    # Start from a guess that is far from the boundary conditions everywhere but the ends.
    N = 9
    guess = straight_line(problem, tr, N) + 0.3
    sol = tr.solve(problem, N, guess)
    assert sol.success
    assert np.max(np.abs(sol.x[0] - problem.x0)) <= 1e-12
    assert np.max(np.abs(sol.x[-1] - problem.xT)) <= 1e-12
    assert sol.T == T
    assert sol.t_points[0] == 0.0 and sol.t_points[-1] == T


def constraint_function(tr, problem, N) -> ca.Function:
    nlp = tr.nlp(N, problem.limited_states(), problem.f)
    return ca.Function("g", [nlp.problem["x"], nlp.problem["p"]], [nlp.problem["g"]])


@pytest.mark.parametrize("tr", [Trapezoidal(), HermiteSimpson()], ids=lambda t: t.name)
def test_the_decision_vector_layout_is_the_documented_one(double_integrator, tr):
    """z = [w_0, ..., w_{P-1}, T], w_j = (x_j, u_j), points in time order; HS midpoints at odd
    j at t_k + h/2. Checked by feeding the returned points back into the NLP's own constraint
    and energy functions: the defects vanish only for the documented order."""
    problem = make_problem(double_integrator)
    N = 8
    h = T / N
    sol = solve(tr, problem, N)
    P = tr.n_points(N)
    assert P == tr.points_per_segment * N + 1
    assert sol.points.shape == (P, NX + 1)
    assert sol.t_points.shape == (P,)
    assert np.all(np.diff(sol.t_points) > 0)
    np.testing.assert_allclose(sol.t_points, np.linspace(0, T, P), rtol=0, atol=1e-15)
    # Points are in time order: theta (monotone here) rises from point to point.
    assert np.all(np.diff(sol.x[:, 0]) > 0)
    if tr.name == "hermite-simpson":
        np.testing.assert_allclose(
            sol.t_points[1::2], sol.t_points[0:-1:2] + h / 2, rtol=0, atol=1e-15
        )
        # odd points are the midpoints: the analytic solution there
        np.testing.assert_allclose(sol.x[1::2, 0], theta_star(sol.t_points[1::2]), atol=1e-9)
    g_fn = constraint_function(tr, problem, N)
    nlp = tr.nlp(N, problem.limited_states(), problem.f)
    p = np.concatenate([problem.params.vector(), [0.0, 1.0]])
    z = np.concatenate([sol.points.ravel(), [sol.T]])
    g = np.asarray(g_fn(z, p)).ravel().reshape(N, -1)
    assert np.max(np.abs(g[:, : tr.n_defects])) < 1e-9
    assert float(nlp.energy_fn(z)) == pytest.approx(sol.energy, rel=1e-12)
    # Any other order breaks the defects: e.g. points reversed, or (HS) knots before midpoints.
    wrong = [sol.points[::-1]]
    if tr.name == "hermite-simpson":
        wrong.append(np.vstack([sol.points[0::2], sol.points[1::2]]))
    for w in wrong:
        zw = np.concatenate([w.ravel(), [sol.T]])
        gw = np.asarray(g_fn(zw, p)).ravel().reshape(N, -1)
        assert np.max(np.abs(gw[:, : tr.n_defects])) > 1e-3


@pytest.mark.xfail(
    strict=True,
    reason="src bug (rdip.feedforward.transcription): the frozen states alpha, beta, alpha_dot, "
    "beta_dot (f = 0, zero at both ends) make 4 equality rows linearly dependent on every mesh: "
    "IPOPT's default fixed_variable_treatment=make_parameter drops the fixed end values, leaving "
    "each frozen state N (trapezoidal) or 2N (HS) defect rows on N-1 or 2N-1 free values "
    "(Jacobian rank = rows - 4, measured on failing and solving meshes alike). On HS N in "
    "{3, 5, 6, 7} and trapezoidal N in 11..17, MUMPS with its default scaling "
    "(mumps_scaling=77, mumps_permuting_scaling=7) reports the regularised KKT matrix singular "
    "(INFO(1) = -10) for every correction IPOPT tries (delta_c 5.6e-9, delta_x up to 1e20; a "
    "1e4 times larger delta_c does not help), so no step is computed and the restoration phase "
    "fails at iteration 1 (Restoration_Failed; HS N=3 Infeasible_Problem_Detected). The QP is "
    "feasible and convex: fixed_variable_treatment=relax_bounds, mumps_scaling=0 or "
    "mumps_permuting_scaling=0 each solve these meshes in 5-7 iterations",
)
@pytest.mark.parametrize(
    ("tr", "N"), [(HermiteSimpson(), 5), (Trapezoidal(), 12)], ids=["hs5", "trap12"]
)
def test_degenerate_problem_solves_on_every_mesh(double_integrator, tr, N):
    """The double integrator's frozen pendulum states (alpha' = beta' = alpha_dot' = beta_dot' =
    0, fixed to 0 at both ends) make the defect Jacobian rank-deficient. The problem is feasible
    and convex; it should solve on any mesh."""
    problem = make_problem(double_integrator)
    sol = tr.solve(problem, N, straight_line(problem, tr, N))
    assert sol.success, sol.status


@pytest.mark.parametrize("tr", [Trapezoidal(), HermiteSimpson()], ids=lambda t: t.name)
def test_the_mapped_nlp_is_the_expanded_one(tr):
    """Fine meshes use the segment function mapped over the mesh instead of one expanded SX
    graph: the same constraints, row for row, and the same objective at any point."""
    problem = TransitionProblem(load_catalogue().get(11))
    N = 7
    limited = problem.limited_states()
    rng = np.random.default_rng(3)
    z = rng.normal(size=tr.n_points(N) * (NX + 1) + 1)
    z[-1] = 2.5
    p = np.concatenate([problem.params.vector(), [0.3, 1.0]])
    out = []
    for expand in (True, False):
        nlp = tr.nlp(N, limited, problem.f, expand=expand)
        fg = ca.Function(
            "fg", [nlp.problem["x"], nlp.problem["p"]], [nlp.problem["f"], nlp.problem["g"]]
        )
        out.append([np.asarray(v).ravel() for v in fg(z, p)])
    np.testing.assert_allclose(out[1][1], out[0][1], rtol=1e-12, atol=1e-12)
    assert out[1][0][0] == pytest.approx(out[0][0][0], rel=1e-14)


@pytest.mark.parametrize("tr", [Trapezoidal(), HermiteSimpson()], ids=lambda t: t.name)
def test_the_mapped_nlp_derivatives_are_casadis(tr):
    """The mapped NLP hands IPOPT a Jacobian and a Lagrangian Hessian assembled from one
    segment's derivatives (shared knots and T summed over segments): the same sparsity and
    the same values as the derivatives CasADi generates for the NLP, to 1e-12, at a point with
    a free T and a nonzero time weight (every term of the Hessian, T's row included)."""
    problem = TransitionProblem(load_catalogue().get(11))
    N = 7
    nlp = tr.nlp(N, problem.limited_states(), problem.f, expand=False)
    assert nlp.derivatives is not None
    rng = np.random.default_rng(4)
    z = rng.normal(size=tr.n_points(N) * (NX + 1) + 1)
    z[-1] = 2.5
    p = np.concatenate([problem.params.vector(), [0.3, 1.0]])
    lam_g = rng.normal(size=nlp.problem["g"].shape[0])
    auto = ca.nlpsol("auto", "ipopt", nlp.problem, {"print_time": False})
    pairs = (
        (auto.get_function("nlp_jac_g")(z, p)[1], nlp.derivatives["jac_g"](z, p)[1]),
        (
            auto.get_function("nlp_hess_l")(z, p, 0.7, lam_g),
            nlp.derivatives["hess_lag"](z, p, 0.7, lam_g),
        ),
    )
    for ref, ours in pairs:
        assert ours.sparsity() == ref.sparsity()
        scale = float(np.max(np.abs(ref.full())))
        np.testing.assert_allclose(ours.full(), ref.full(), rtol=0, atol=1e-12 * scale)


def test_minimum_time_keeps_casadis_derivatives():
    """The minimum-time (hull) NLP was measured with CasADi's own derivatives: it keeps them."""
    problem = TransitionProblem(load_catalogue().get(2)).minimum_time()
    nlp = HermiteSimpson().nlp(120, problem.limited_states(), problem.f, hull=True)
    assert not nlp.expand and nlp.derivatives is None


def test_the_hull_row_bounds_the_whole_quadratic_input():
    """Minimum time bounds u by the middle Bernstein coefficient 2 u_m - (u_0 + u_1)/2 of the
    quadratic: with it and the end values inside [-1, 1], the quadratic is inside on the whole
    segment; the values at s = 1/4, 3/4 alone allow overshoots (bang-bang switches). And the
    free-time NLP's first u row of each segment is that coefficient."""
    from rdip.core.interpolants import quadratic

    rng = np.random.default_rng(5)
    u0, um, u1 = rng.uniform(-1, 1, (3, 20000, 1))
    s = np.linspace(0.0, 1.0, 401)[None, :]
    q = np.abs(quadratic(u0, um, u1, s))
    hull = np.abs(2 * um - (u0 + u1) / 2)[:, 0] <= 1
    assert np.max(q[hull]) <= 1 + 1e-12
    quarter = (np.abs(quadratic(u0, um, u1, 0.25)) <= 1) & (
        np.abs(quadratic(u0, um, u1, 0.75)) <= 1
    )
    assert np.max(q[quarter[:, 0]]) > 1.05
    problem = TransitionProblem(load_catalogue().get(2)).minimum_time()
    tr, N = HermiteSimpson(), 3
    limited = problem.limited_states()
    nlp = tr.nlp(N, limited, problem.f, hull=True)
    g_fn = ca.Function("g", [nlp.problem["x"], nlp.problem["p"]], [nlp.problem["g"]])
    z = rng.normal(size=tr.n_points(N) * (NX + 1) + 1)
    p = np.concatenate([problem.params.vector(), [1.0, 1e-7]])
    rows = np.asarray(g_fn(z, p)).ravel().reshape(N, -1)
    U = z[:-1].reshape(-1, NX + 1)[:, NX]
    first_u_row = tr.n_defects + 2 * len(limited)
    np.testing.assert_allclose(
        rows[:, first_u_row], 2 * U[1::2] - (U[0:-1:2] + U[2::2]) / 2, rtol=1e-13, atol=1e-13
    )


def test_a_warm_refinement_on_the_mapped_nlp_finds_the_expanded_solution(monkeypatch):
    """Fixed-T refinement solves every rung on the mapped NLP (segment-wise derivatives); from
    the same warm start it converges to the expanded NLP's solution, and refine_step asks for
    the mapped NLP (minimum time: the default)."""
    from rdip.feedforward.guesses import resampled
    from rdip.feedforward.pipeline import SolverSettings
    from rdip.feedforward.refine import refine_step
    from rdip.feedforward.trajectory import Trajectory

    problem = TransitionProblem(load_catalogue().get(11))
    hs = HermiteSimpson()
    coarse = hs.solve(problem, 50, straight_line(problem, hs, 50), backoff=5e-4)
    traj = Trajectory.from_solution(coarse, problem.params)
    guess = resampled(traj, hs, 80, problem.T)
    sols = [
        hs.solve(problem, 80, guess, problem.T, 150, 5e-4, warm=True, expand=e)
        for e in (True, False)
    ]
    assert all(s.success for s in sols)
    np.testing.assert_allclose(sols[1].points, sols[0].points, rtol=0, atol=1e-7)
    assert sols[1].energy == pytest.approx(sols[0].energy, rel=1e-9)

    asked = []

    def record(self, *args, expand=None, **kwargs):
        asked.append(expand)
        return sols[0]

    monkeypatch.setattr(HermiteSimpson, "solve", record)
    monkeypatch.setattr("rdip.feedforward.refine.verify", lambda *a, **k: None)
    monkeypatch.setattr(Trajectory, "sample", lambda *a, **k: None)
    for prob in (problem, problem.minimum_time()):
        try:
            refine_step(prob, traj, 80, "test", SolverSettings(), [], lambda m: None)
        except AttributeError:  # the stubbed verification has no figures to report
            pass
    assert asked == [False, None]
