"""Independent verification catches what it must: limits between knots, wrong states, boundary
misses, an inaccurate sampled file; and its integrator is accurate (against SciPy's DOP853)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rdip.core.integrate import propagate_intervals
from rdip.core.model import NX, dynamics
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.guesses import straight_line
from rdip.feedforward.pipeline import SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import HermiteSimpson
from rdip.feedforward.verify import (
    Check,
    Tolerances,
    knot_interval_errors,
    limit_use,
    verify,
    window_error,
)


@pytest.fixture(scope="module")
def problem() -> TransitionProblem:
    return TransitionProblem(load_catalogue().get(11))


@pytest.fixture(scope="module")
def genuine(problem):
    """The pipeline's verified solution of transition 11 (EP0 -> EP3, T = 2.5 s)."""
    result = solve_transition(problem, SolverSettings(starts=1))
    assert result.verification.passed, result.verification.reasons
    return result


def rebuilt(traj: Trajectory, x: np.ndarray, params) -> Trajectory:
    """`traj` with other knot states (xdot recomputed from the model)."""
    return Trajectory.from_knots(traj.kind, traj.t, x, traj.u, params, traj.u_mid)


def test_the_genuine_solution_passes_every_check(genuine, problem):
    v = verify(genuine.trajectory, problem, Tolerances(), genuine.sampled)
    assert v.passed and v.reasons == ()
    assert v.bc_error <= 1e-8
    assert v.dynamics_error_angles <= 5e-5
    assert v.window_error is not None and v.window_error <= 1e-4
    assert max(v.limit_use.values()) <= 100.0


# ---- (a) limits between knots -------------------------------------------------------------------


def test_theta_dot_overshoot_between_knots_is_caught(problem):
    """Hermite-Simpson kind: theta_dot is the cubic Hermite through its knot values with slopes
    u. Knots at 6.9 rad/s (limit 7) with u = +40 then -40 rad/s^2 over h = 0.1 s peak at
    6.9 + h/8 (40 + 40) = 7.9 rad/s in the middle."""
    p = problem.params
    t = np.array([0.0, 0.1, 0.2])
    x = np.zeros((3, NX))
    x[:, 1] = -np.pi  # pendulums hanging (EP0)
    x[:, 0] = [0.0, 0.69, 1.38]
    x[:, 3] = 6.9
    u = np.array([40.0, -40.0, 40.0])
    traj = Trajectory.from_knots("hermite-simpson", t, x, u, p, u_mid=np.zeros(2))
    lim = problem.limits
    # Every knot is inside every limit ...
    assert np.all(np.abs(traj.x[:, 3]) < lim.theta_dot_max)
    assert np.all(np.abs(traj.x[:, 0]) < lim.theta_max)
    assert np.all(np.abs(traj.u) < lim.u_max)
    # ... but the interpolant is not.
    assert np.max(traj.state(np.linspace(0, 0.2, 201))[:, 3]) == pytest.approx(7.9, abs=1e-3)
    use = limit_use(traj, problem)
    assert use["theta_dot"] == pytest.approx(100 * 7.9 / 7.0, rel=1e-6)
    v = verify(traj, problem)
    assert not v.passed
    limit_reasons = [f.message for f in v.failures if f.check is Check.LIMITS]
    assert len(limit_reasons) == 1, v.reasons
    assert limit_reasons[0].startswith("limit on theta_dot exceeded between knots")
    assert "112.857" in limit_reasons[0]


def test_theta_overshoot_between_knots_is_caught(problem):
    """Trapezoidal kind: theta quadratic, x_k + f_k tau + tau^2/(2h) (f_k+1 - f_k). Knots at
    1.45 rad (limit 1.5) with theta_dot = +6 then -6 rad/s, h = 0.1 s: 1.45 + 0.3 - 0.15 = 1.6
    rad at the middle."""
    p = problem.params
    t = np.array([0.0, 0.1])
    x = np.zeros((2, NX))
    x[:, 1] = -np.pi
    x[:, 0] = 1.45
    x[:, 3] = [6.0, -6.0]
    traj = Trajectory.from_knots("trapezoidal", t, x, np.zeros(2), p)
    assert np.all(np.abs(traj.x[:, 0]) < problem.limits.theta_max)
    assert traj.state([0.05])[0, 0] == pytest.approx(1.6, abs=1e-12)
    v = verify(traj, problem)
    limit_reasons = [f.message for f in v.failures if f.check is Check.LIMITS]
    assert limit_reasons == [
        f"limit on theta exceeded between knots: {100 * 1.6 / 1.5:.5f} % of the limit"
    ]
    assert not v.passed


# ---- (b) a wrong state --------------------------------------------------------------------------


@pytest.mark.parametrize(("state", "delta"), [(1, 1e-3), (2, -2e-4), (3, 2e-2)])
def test_a_perturbed_knot_fails_the_dynamics_check(genuine, problem, state, delta):
    traj = genuine.trajectory
    k = traj.t.size // 3
    x = traj.x.copy()
    x[k, state] += delta
    bad = rebuilt(traj, x, problem.params)
    v = verify(bad, problem)
    assert not v.passed
    assert any(f.check is Check.DYNAMICS for f in v.failures), v.reasons
    assert v.mesh_fixable  # a finer mesh cures a dynamics error
    assert v.dynamics_error_angles > 5e-5
    # The error is located at the intervals next to the perturbed knot.
    per = v.dynamics_error_per_interval
    assert int(np.argmax(per)) in (k - 1, k)
    others = np.delete(per, [k - 1, k])
    assert np.max(others) <= 5e-5
    # Boundaries untouched: no boundary complaint.
    assert not any(f.check is Check.BOUNDARY for f in v.failures)


# ---- (c) boundary miss --------------------------------------------------------------------------


@pytest.mark.parametrize(("end", "state", "delta"), [(0, 2, 1e-6), (-1, 6, -3e-7), (-1, 0, 2e-8)])
def test_a_boundary_miss_is_caught(genuine, problem, end, state, delta):
    traj = genuine.trajectory
    x = traj.x.copy()
    x[end, state] += delta
    v = verify(rebuilt(traj, x, problem.params), problem)
    assert v.bc_error == pytest.approx(abs(delta), rel=1e-6)
    assert not v.passed
    assert f"boundary conditions miss by {abs(delta):.2e}" in v.reasons[0]
    assert v.failures[0].check is Check.BOUNDARY
    # A missed boundary condition is no matter of the mesh: refinement must stop, not grow N.
    assert not v.mesh_fixable


def test_the_boundary_tolerance_is_honoured(genuine, problem):
    traj = genuine.trajectory
    x = traj.x.copy()
    x[-1, 2] += 5e-9  # below bc_tol = 1e-8
    v = verify(rebuilt(traj, x, problem.params), problem)
    assert v.passed, v.reasons
    assert v.bc_error == pytest.approx(5e-9, rel=1e-6)


# ---- (d) the integrator -------------------------------------------------------------------------


def dop853_interval(traj: Trajectory, k: int, params) -> np.ndarray:
    """Reference: SciPy DOP853 (rtol = atol = 1e-12) over knot interval k under traj's u."""

    def rhs(t, x):
        return dynamics(x, traj.input(np.array([t]))[0], params)

    sol = solve_ivp(
        rhs, (traj.t[k], traj.t[k + 1]), traj.x[k], method="DOP853", rtol=1e-12, atol=1e-12
    )
    assert sol.success
    return sol.y[:, -1]


@pytest.fixture(scope="module")
def reference_ends(genuine, problem):
    traj = genuine.trajectory
    ks = np.linspace(0, traj.n_segments - 1, 12).round().astype(int)
    return ks, np.array([dop853_interval(traj, k, problem.params) for k in ks])


def test_knot_interval_errors_match_dop853(genuine, problem, reference_ends):
    """The verification's figure |x_RK4(t_k+1) - x_k+1| equals the DOP853 one to 1e-8: the
    integrator's own error is far below the 5e-5 rad it judges (measured: 4e-10)."""
    traj = genuine.trajectory
    ks, ends = reference_ends
    err = knot_interval_errors(traj, problem)
    assert err.shape == (traj.n_segments, NX)
    ref = np.abs(ends - traj.x[ks + 1])
    assert np.max(np.abs(err[ks] - ref)) < 1e-8
    # and the figure itself is not trivially zero: it measures the collocation error
    assert np.max(ref[:, :3]) > 1e-9


def test_propagate_intervals_converges_at_fourth_order(genuine, problem, reference_ends):
    traj = genuine.trajectory
    ks, ends = reference_ends
    h = np.diff(traj.t)[ks]
    um = traj.input(traj.t[ks] + h / 2)  # the Hermite-Simpson midpoint input
    np.testing.assert_allclose(um, traj.u_mid[ks], rtol=1e-12, atol=1e-12)
    errors = {}
    for sub in (2, 4, 16, 64):
        out = propagate_intervals(
            traj.x[ks], traj.u[ks], um, traj.u[ks + 1], h, problem.params, sub
        )
        errors[sub] = float(np.max(np.abs(out - ends)))
    # RK4: error ~ (h / substeps)^4; measured 2.5e-5, 1.3e-6, 4.3e-9, 1.4e-11.
    assert errors[64] < 1e-10
    assert 8 < errors[2] / errors[4] < 32
    assert 100 < errors[4] / errors[16] < 600


def test_propagate_intervals_on_a_long_interval(problem):
    """A single 0.1 s interval from a swinging state under a quadratic input, against DOP853."""
    p = problem.params
    x0 = np.array([0.3, -2.0, 0.5, 2.0, -4.0, 6.0, 0.01])
    H = 0.1

    def u(t):
        return 5 + 30 * t - 400 * t**2

    ref = solve_ivp(
        lambda t, x: dynamics(x, u(t), p), (0, H), x0, method="DOP853", rtol=1e-12, atol=1e-12
    ).y[:, -1]
    out = propagate_intervals(x0[None], u(0), u(H / 2), u(H), H, p, 200)[0]
    assert np.max(np.abs(out - ref)) < 1e-9
    coarse = propagate_intervals(x0[None], u(0), u(H / 2), u(H), H, p, 4)[0]
    assert np.max(np.abs(coarse - ref)) > 1e-7  # the comparison can tell a coarse step


# ---- (e) the window check -----------------------------------------------------------------------


def test_the_genuine_sampled_file_passes_the_window_check(genuine, problem):
    s = genuine.sampled
    assert s.kind == "sampled"
    np.testing.assert_allclose(np.diff(s.t), 1e-3, rtol=0, atol=1e-12)
    err = window_error(s, problem, 0.010)
    assert err <= 1e-4
    assert err == genuine.verification.window_error
    assert err > 0  # a real figure, measured 2.8e-5 rad


def test_a_coarse_solution_fails_the_window_check(problem):
    hs = HermiteSimpson()
    N = 25
    sol = hs.solve(problem, N, straight_line(problem, hs, N))
    assert sol.success, sol.status
    coarse = Trajectory.from_solution(sol, problem.params)
    err = window_error(coarse.sample(1000.0, problem.params), problem, 0.010)
    assert err > 1e-4  # measured 8.7e-3 rad
    v = verify(coarse, problem)
    assert not v.passed
