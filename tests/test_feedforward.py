"""The feedforward pipeline: a clear error when a transition is infeasible (library and CLI), time
reversibility without friction, and what a result on a real transition guarantees."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.core.params import Params
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolveError, SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.verify import Tolerances, limit_use, verify

FAST = SolverSettings(starts=1)


@pytest.fixture(scope="module")
def catalogue():
    return load_catalogue()


def simpson_energy(traj) -> float:
    """integral u^2 dt of a Hermite-Simpson trajectory by its own (Simpson) quadrature."""
    h = np.diff(traj.t)
    return float(np.sum(h / 6 * (traj.u[:-1] ** 2 + 4 * traj.u_mid**2 + traj.u[1:] ** 2)))


# ---- (a) infeasible: a clear error ---------------------------------------------------------------


def test_an_infeasible_transition_raises_a_clear_solve_error(catalogue):
    """Transition 11 in 0.3 s: swinging both pendulums up takes far more than |u| <= 50 allows."""
    problem = TransitionProblem(catalogue.get(11).with_(T=0.3))
    with pytest.raises(SolveError) as info:
        solve_transition(problem, FAST)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("transition 11: EP0 -> EP3 (T = 0.3 s")
    for limit in ("|theta| <= 1.5 rad", "|theta_dot| <= 7 rad/s", "|u| <= 50 rad/s^2"):
        assert limit in msg
    active = re.search(r"active limits: (.*?)\. Try", msg)
    assert active, msg
    assert re.search(r"\bu \(in \d+ of \d+ solves\)", active.group(1)), msg
    assert "IPOPT:" in msg
    assert "Try a longer T" in msg and "wider limits" in msg


def write_catalogue(path: Path, T: float) -> Path:
    path.write_text(
        "schema = 1\n"
        'name = "too fast"\n\n'
        "[[transition]]\n"
        "number = 11\n"
        'start = "EP0"\n'
        'end = "EP3"\n'
        f"T = {T}\n"
        "theta_max = 1.5\n"
        "theta_dot_max = 7.0\n"
        "u_max = 50.0\n"
    )
    return path


def test_the_cli_reports_an_infeasible_transition_and_writes_nothing(tmp_path, capsys):
    cat = write_catalogue(tmp_path / "fast.toml", 0.3)
    out = tmp_path / "out"
    rc = main(
        [
            "solve",
            "--catalogue",
            str(cat),
            "--transition",
            "11",
            "--out",
            str(out),
            "--no-cache",
            "--workers",
            "1",
        ]
    )
    stdout, stderr = capsys.readouterr()
    assert rc == 2
    assert "Traceback" not in stderr
    errors = [ln for ln in stderr.splitlines() if ln.startswith("rdip: error:")]
    assert len(errors) == 1, stderr
    assert stderr.rstrip("\n").splitlines()[-1] == errors[0]
    line = errors[0]
    assert line.startswith("rdip: error: transition 11: EP0 -> EP3 (T = 0.3 s")
    assert "active limits: u" in line and "Try a longer T" in line
    assert stdout == ""
    assert not out.exists()
    # no staging folder left behind either
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fast.toml"]


# ---- (b) time reversibility ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def frictionless():
    return Params().replace(c1=0.0, c2=0.0)


@pytest.fixture(scope="module")
def forward(catalogue, frictionless):
    """Transition 11 (EP0 -> EP3, T = 2.5 s) without friction."""
    result = solve_transition(TransitionProblem(catalogue.get(11), frictionless), FAST)
    assert result.verification.passed
    return result


def test_reversal_twice_is_the_identity(forward, frictionless):
    traj = forward.trajectory
    back = traj.time_reversed(frictionless).time_reversed(frictionless)
    np.testing.assert_allclose(back.t, traj.t, rtol=0, atol=1e-14)
    np.testing.assert_allclose(back.x, traj.x, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(back.u, traj.u)
    np.testing.assert_array_equal(back.u_mid, traj.u_mid)


def test_the_reversed_solution_solves_the_reverse_transition(catalogue, forward, frictionless):
    tr11, tr12 = catalogue.get(11), catalogue.get(12)
    assert (tr12.start, tr12.end, tr12.T) == (tr11.end, tr11.start, tr11.T)
    # Transition 12 allows |theta_dot| <= 8 rad/s, 11 only 7: 11's limits are inside 12's.
    assert tr12.limits.theta_dot_max >= tr11.limits.theta_dot_max
    problem12 = TransitionProblem(tr12, frictionless)
    rev = forward.trajectory.time_reversed(frictionless)
    np.testing.assert_allclose(rev.state(rev.t[:1])[0], tr12.x0, atol=1e-12)
    v = verify(rev, problem12, Tolerances(), rev.sample(1000.0, frictionless))
    assert v.passed, v.reasons
    assert v.window_error is not None
    # The same cost: u is the same function of time run backwards.
    assert simpson_energy(rev) == pytest.approx(forward.cost, rel=1e-12)
    assert simpson_energy(forward.trajectory) == pytest.approx(forward.cost, rel=1e-12)
    # The check can tell: the same knots reversed without negating the rates and int_theta
    # meet every boundary condition (the rates are zero there) but not the dynamics.
    naive = Trajectory.from_knots(
        "hermite-simpson",
        rev.t,
        forward.trajectory.x[::-1],
        rev.u,
        frictionless,
        rev.u_mid,
    )
    v_naive = verify(naive, problem12)
    assert v_naive.bc_error <= 1e-12
    assert not v_naive.passed
    assert any(r.startswith("dynamics error") for r in v_naive.reasons)


def test_solving_the_reverse_transition_costs_no_more(catalogue, forward, frictionless):
    problem12 = TransitionProblem(catalogue.get(12), frictionless)
    rev = forward.trajectory.time_reversed(frictionless)
    result = solve_transition(problem12, FAST, guesses=(("reversed 11", rev),))
    assert result.verification.passed, result.verification.reasons
    assert result.cost <= forward.cost * (1 + 1e-5)
    # The reversed guess was tried and converged on the coarse mesh.
    from_guess = [a for a in result.attempts if a.guess == "reversed 11"]
    assert from_guess and from_guess[0].status == "Solve_Succeeded"
    # The two optima are the same motion: costs agree closely (measured 8e-7 relative).
    assert result.cost == pytest.approx(forward.cost, rel=1e-4)


def test_a_ceiling_skips_the_refinement_of_motions_that_cannot_win(
    catalogue, forward, frictionless
):
    """The reverse pass refines a coarse motion only if it may beat the solution in hand: with
    a ceiling far below the optimum nothing is refined (one solve on the coarse mesh, then a
    SolveError naming the ceiling); with the optimum's own cost as ceiling it is."""
    problem12 = TransitionProblem(catalogue.get(12), frictionless)
    rev = forward.trajectory.time_reversed(frictionless)
    only_guess = SolverSettings(starts=0, explore=())
    with pytest.raises(SolveError, match="not refined"):
        solve_transition(problem12, only_guess, guesses=(("reversed 11", rev),), ceiling=100.0)
    result = solve_transition(
        problem12, only_guess, guesses=(("reversed 11", rev),), ceiling=forward.cost
    )
    assert result.verification.passed
    assert result.cost == pytest.approx(forward.cost, rel=1e-4)


def _off_rig() -> Params:
    """benchmarks/off_rig.py's rig (every parameter 10 % off), loaded from its one definition."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "off_rig.py"
    spec = importlib.util.spec_from_file_location("off_rig", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.off_rig()


@pytest.mark.slow  # ~25 s
def test_a_rival_motion_that_refines_cheaper_is_kept(catalogue):
    """The lowest-cost rule refines every polished motion that may still win, not only the one
    cheapest on the coarse mesh: on the 10 %-off rig, transition 11's 20 starts find a motion
    cheaper at N = 50 that refines to more (601 against 519), and the kept solution must
    still be the cheaper one that 5 starts keep."""
    problem = TransitionProblem(catalogue.get(11), _off_rig())
    few = solve_transition(problem, SolverSettings(starts=5))
    many = solve_transition(problem, SolverSettings(starts=20))
    assert few.verification.passed and many.verification.passed
    assert many.cost <= few.cost * (1 + 1e-6)
    refined = {a.guess for a in many.attempts if a.stage.startswith("refine")}
    assert len(refined) >= 2, refined  # a rival motion was refined too


# ---- (c) a real transition ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def result7(catalogue):
    return solve_transition(TransitionProblem(catalogue.get(7)), FAST)


def test_a_pipeline_result_is_verified_and_within_its_limits(result7):
    r = result7
    problem = r.problem
    for traj in (r.trajectory, r.sampled):
        assert np.max(np.abs(traj.x[0] - problem.x0)) <= 1e-8
        assert np.max(np.abs(traj.x[-1] - problem.xT)) <= 1e-8
        assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(problem.T, abs=1e-12)
    v = r.verification
    assert v.passed and v.reasons == ()
    assert set(v.limit_use) >= {"theta", "theta_dot", "u"}
    assert all(use <= 100.0 for use in v.limit_use.values()), v.limit_use
    # The figures are reproducible from the trajectory alone.
    again = verify(r.trajectory, problem, Tolerances(), r.sampled)
    assert again.passed
    assert again.limit_use == limit_use(r.trajectory, problem) == v.limit_use
    assert again.window_error == v.window_error <= 1e-4
    # The sampled file stays within the limits too (on its own, denser grid).
    lim = problem.limits
    assert np.max(np.abs(r.sampled.x[:, 0])) <= lim.theta_max
    assert np.max(np.abs(r.sampled.x[:, 3])) <= lim.theta_dot_max
    assert np.max(np.abs(r.sampled.u)) <= lim.u_max
    assert r.solution.success and r.solution.transcription == "hermite-simpson"
    assert r.energy == r.solution.energy > 0
    # Fixed duration: the objective is the energy itself (time weight 0, energy weight 1).
    assert r.cost == pytest.approx(r.energy, rel=1e-12)


def test_kept_explains_the_choice(result7):
    r = result7
    m = re.match(
        r"kept (?P<origin>.+?) refined to (?P<tr>[\w-]+) N = (?P<N>\d+): "
        r"lowest-cost verified solution, J = (?P<J>[\d.]+)",
        r.kept,
    )
    assert m, r.kept
    assert m["tr"] == r.solution.transcription
    assert int(m["N"]) == r.solution.n_segments
    assert m["J"] == f"{r.energy:.2f}"
    refined = [a for a in r.attempts if a.stage == "refine" and a.verified]
    assert refined, r.attempts
    assert any(a.guess == m["origin"] for a in refined)
    assert min(a.energy for a in refined) == pytest.approx(r.energy, rel=1e-12)


# ---- (d) minimum time ---------------------------------------------------------------------------


@pytest.mark.slow  # ~20 s
def test_minimum_time_reaches_the_best_known_time_of_transition_2(catalogue):
    """Transition 2 (EP1 -> EP2) has the best known minimum time 1.175 s: the pipeline's
    minimum-time solution (straight-line starts only) reaches it and passes the same
    verification as every solution, the 1 kHz window check included. Its T/catalogue-T and
    bang-bang u: |u| touches its limit, nowhere beyond it between the points."""
    problem = TransitionProblem(catalogue.get(2)).minimum_time()
    r = solve_transition(problem, SolverSettings(min_time_starts=0, min_time_shooting=0))
    assert r.verification.passed, r.verification.reasons
    assert r.verification.window_error <= 1e-4
    assert r.solution.T <= 1.175
    assert r.solution.T < 0.5 * catalogue.get(2).T
    assert r.cost == pytest.approx(r.solution.T + problem.energy_weight * r.energy, rel=1e-12)
    assert 99.9 <= r.verification.limit_use["u"] <= 100.0 * (1 + 1e-6)


def test_shooting_starts_are_the_model_simulated_under_limit_respecting_arm_profiles(catalogue):
    """Each shooting start (transition 4, minimum time) begins at the start state, its arm
    ends exactly at the end state's theta and theta_dot, u stays within the drawing's 15 % and
    theta within its limit, and its pendulums are the model integrated under its u: one RK4
    step from every grid point lands on the next (the dynamically consistent guess the
    kinematic seeds are not). The same seed gives the same starts, ranked nearest first."""
    from rdip.core.integrate import rk4
    from rdip.feedforward.guesses import shooting

    problem = TransitionProblem(catalogue.get(4)).minimum_time()
    lim = problem.limits
    starts = shooting(problem, np.random.default_rng(7), 60, (0.6, 1.4), 5, n_steps=100)
    again = shooting(problem, np.random.default_rng(7), 60, (0.6, 1.4), 5, n_steps=100)
    assert len(starts) == 5
    p = problem.params.vector()
    misses = []
    for tr, tr2 in zip(starts, again, strict=True):
        np.testing.assert_array_equal(tr.x, tr2.x)
        np.testing.assert_allclose(tr.x[0], problem.x0, atol=0)
        assert abs(tr.x[-1, 0] - problem.xT[0]) < 1e-9
        assert abs(tr.x[-1, 3] - problem.xT[3]) < 1e-9
        assert np.max(np.abs(tr.u)) <= 1.15 * lim.u_max
        assert np.max(np.abs(tr.x[:, 0])) <= lim.theta_max
        h = tr.t[1] - tr.t[0]
        for k in (0, 37, 99):
            u0, u1 = tr.u[k], tr.u[k + 1]

            def rhs(x, s, u0=u0, u1=u1):  # u linear over the step, as simulated
                return np.asarray(problem.f(x, u0 + (u1 - u0) * s, p)).ravel()

            np.testing.assert_allclose(rk4(rhs, tr.x[k], h), tr.x[k + 1], rtol=0, atol=1e-9)
        err = tr.x[-1] - problem.xT
        misses.append(abs(err[1]) + abs(err[2]) + 0.1 * (abs(err[4]) + abs(err[5])))
    assert misses == sorted(misses)


@pytest.mark.slow  # ~1-2 min
def test_minimum_time_of_transition_4_from_shooting_starts_reaches_the_best_known_time(catalogue):
    """Transition 4 (EP3 -> EP2): from the shooting starts (no kinematic seeds) the pipeline
    reaches the best known 1.078 s, which 120 seeded starts did not (1.249 s): verified like
    every solution, the 1 kHz window check included. And it is a minimum: the fixed-T
    minimum-energy problem at 0.99 T, started from this very motion, has no solution."""
    problem = TransitionProblem(catalogue.get(4)).minimum_time()
    r = solve_transition(problem, SolverSettings(min_time_starts=0))
    assert r.verification.passed, r.verification.reasons
    assert r.verification.window_error <= 1e-4
    assert r.solution.T <= 1.078
    assert "shooting start" in r.kept
    from rdip.feedforward.guesses import resampled
    from rdip.feedforward.transcription import get_transcription

    hs = get_transcription("hermite-simpson")
    shorter = TransitionProblem(catalogue.get(4)).with_duration(0.99 * r.solution.T)
    guess = resampled(r.trajectory, hs, 100, shorter.T)
    sol = hs.solve(shorter, 100, guess, max_iter=500, backoff=0.0)
    assert not sol.success, sol.status


def test_minimum_time_bounds_the_limited_states_cubic_by_its_control_polygon(catalogue):
    """Minimum time bounds each limited state's cubic by its inner Bernstein coefficients
    x_k + h f_k / 3 and x_k+1 - h f_k+1 / 3: with them and the end values inside [-1, 1], the
    cubic is inside on the whole segment, while its values at s = 1/4, 3/4 alone let it
    overshoot (theta_dot entering its limit at full u). And the free-time NLP's state rows of
    each segment are those coefficients."""
    import casadi as ca

    from rdip.core.interpolants import hermite_cubic
    from rdip.core.model import NX
    from rdip.feedforward.transcription import HermiteSimpson

    rng = np.random.default_rng(3)
    x0, x1 = rng.uniform(-1, 1, (2, 20000, 1))
    f0, f1 = rng.uniform(-6, 6, (2, 20000, 1))
    s = np.linspace(0.0, 1.0, 401)[None, :]
    c = np.abs(hermite_cubic(x0, x1, f0, f1, s))
    polygon = ((np.abs(x0 + f0 / 3) <= 1) & (np.abs(x1 - f1 / 3) <= 1))[:, 0]
    assert np.max(c[polygon]) <= 1 + 1e-12
    quarter = (
        (np.abs(hermite_cubic(x0, x1, f0, f1, 0.25)) <= 1)
        & (np.abs(hermite_cubic(x0, x1, f0, f1, 0.75)) <= 1)
    )[:, 0]
    assert np.max(c[quarter]) > 1.01
    problem = TransitionProblem(catalogue.get(7)).minimum_time()
    tr, N = HermiteSimpson(), 3
    limited = problem.limited_states()
    nlp = tr.nlp(N, limited, problem.f, hull=True)
    g_fn = ca.Function("g", [nlp.problem["x"], nlp.problem["p"]], [nlp.problem["g"]])
    z = rng.normal(size=tr.n_points(N) * (NX + 1) + 1)
    p = problem.params.vector()
    rows = np.asarray(g_fn(z, np.concatenate([p, [1.0, 1e-7]]))).ravel().reshape(N, -1)
    W = z[:-1].reshape(-1, NX + 1)
    F = np.asarray(problem.f(W[:, :NX].T, W[:, NX][None, :], p)).T
    h = z[-1] / N
    L = len(limited)
    for j, i in enumerate(limited):
        np.testing.assert_allclose(
            rows[:, tr.n_defects + j], W[0:-1:2, i] + h * F[0:-1:2, i] / 3, rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            rows[:, tr.n_defects + L + j], W[2::2, i] - h * F[2::2, i] / 3, rtol=1e-12, atol=1e-12
        )
