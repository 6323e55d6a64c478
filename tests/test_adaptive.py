"""Adaptive tracking (rdip.feedback.adaptive): the filter on [dx; c] finds a parameter error
it can see, the law's gain on c is the LQ-optimal response to it, and the design file carries
the settings without changing the hash of designs that do not use them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rdip.core.equilibria import equilibria
from rdip.core.integrate import rk4
from rdip.core.model import dynamics
from rdip.core.params import Params
from rdip.design import load_design
from rdip.feedback.adaptive import (
    AdaptiveTables,
    adaptive_kalman,
    compensation_gains,
    parameter_directions,
)
from rdip.feedback.estimator import (
    NE,
    measurement_noise,
    process_noise,
)
from rdip.feedback.estimator import steady_prior as _steady_prior
from rdip.feedback.hold import hold_gains
from rdip.feedback.sensitivity import parameter_jacobians
from rdip.feedback.tracking import Q_TRACK, discrete_tracking
from rdip.feedforward.trajectory import Trajectory
from support import record_estimates

PARAMS = Params()
DT = 1e-3


@pytest.fixture(scope="module")
def swing():
    """A 1.5 s swing of both hanging pendulums driven by the arm (the nominal model's own
    motion, RK4 on the 1 ms knots), its TVLQR gains and its ZOH model."""
    ep0 = equilibria()[0]
    T = 1.5
    t = np.arange(int(T / DT) + 1) * DT
    u = 40.0 * np.sin(2 * np.pi * t / T) * np.sin(np.pi * t / T)
    x = np.empty((t.size, 7))
    x[0] = ep0.state
    for k in range(t.size - 1):
        # u linear over the sample, as the trapezoidal knots interpolate it
        ua, ub = u[k], u[k + 1]
        x[k + 1] = rk4(
            lambda z, f, ua=ua, ub=ub: dynamics(z, ua + f * (ub - ua), PARAMS), x[k], DT, 4
        )
    traj = Trajectory.from_knots("trapezoidal", t, x, u, PARAMS)
    hd = hold_gains(ep0, PARAMS)
    _, K, Ad, Bd, _ = discrete_tracking(traj, PARAMS, hd.P_d)
    return traj, K, Ad, Bd, hd


def _G(traj, V, n):
    F = parameter_jacobians(traj, PARAMS, (np.arange(n) + 0.5) * DT)
    return DT * (F * PARAMS.vector()[None, None, :]) @ V


def test_the_directions_are_orthonormal_and_ordered_by_what_the_angles_see(swing):
    traj, K, Ad, Bd, _ = swing
    V = parameter_directions(traj, PARAMS, K, Ad, Bd, 4)
    np.testing.assert_allclose(V.T @ V, np.eye(4), atol=1e-12)
    assert np.all(V[Params.index()["g"]] == 0)  # g is a constant of nature, not estimated
    from rdip.feedback.sensitivity import closed_loop_sensitivity

    X = closed_loop_sensitivity(traj, PARAMS, K, Ad, Bd)[:, :3, :].reshape(-1, V.shape[0])
    seen = np.linalg.norm(X @ V, axis=0)
    assert np.all(np.diff(seen) <= 1e-12 * seen[0])


def test_the_filter_finds_a_parameter_error_it_can_see(swing):
    """On the linearised loop (the filter's own model), an error along the directions is
    estimated to within a tenth of its size by the end of the swing, from quantised angles."""
    traj, K, Ad, Bd, hd = swing
    n = K.shape[0]
    V = parameter_directions(traj, PARAMS, K, Ad, Bd, 3)
    G = _G(traj, V, n)
    W, Vm = process_noise(np.array([3e-4, 3e-3, 3e-3])), measurement_noise(True)
    S0 = _steady_prior(Ad[0, :NE, :NE], W, Vm)
    L = adaptive_kalman(Ad, G, W, Vm, S0, level=0.05)
    Kc = compensation_gains(Ad, Bd, G, Q_TRACK, 1.0, hd.P_d, DT)
    rng = np.random.default_rng(3)
    c_true = np.array([0.04, -0.03, 0.02])
    from rdip.core.hardware import ENCODER_RESOLUTION

    q = np.asarray(ENCODER_RESOLUTION)
    x = np.zeros(7)
    z = np.zeros(NE + 3)  # the filter's prediction of [dx; c]
    for k in range(n):
        y = np.round((x[:3] + rng.uniform(-0.5, 0.5, 3) * q) / q) * q  # quantised, dithered
        z = z + L[k] @ (y - z[:3])
        u = -K[k, :NE] @ z[:NE] - Kc[k] @ z[NE:]
        x = Ad[k] @ x + Bd[k] * u + G[k] @ c_true
        z[:NE] = Ad[k, :NE, :NE] @ z[:NE] + Bd[k, :NE] * u + G[k, :NE] @ z[NE:]
    assert abs(z[NE] - c_true[0]) < 0.1 * abs(c_true[0]), (z[NE:], c_true)
    assert np.linalg.norm(z[NE:] - c_true) < 0.5 * np.linalg.norm(c_true)


def _cost(Ad, Bd, G, K, Kc, c, Q, R, H):
    x = np.zeros(7)
    J = 0.0
    for k in range(K.shape[0]):
        u = -K[k] @ x - Kc[k] @ c
        J += (x @ Q @ x + R * u * u) * DT
        x = Ad[k] @ x + Bd[k] * u + G[k] @ c
    return J + x @ H @ x


def test_the_gain_on_c_is_the_lq_optimal_response_to_a_known_error(swing):
    traj, K, Ad, Bd, hd = swing
    n = K.shape[0]
    V = parameter_directions(traj, PARAMS, K, Ad, Bd, 2)
    G = _G(traj, V, n)
    Kc = compensation_gains(Ad, Bd, G, Q_TRACK, 1.0, hd.P_d, DT)
    assert np.all(compensation_gains(Ad, Bd, 0 * G, Q_TRACK, 1.0, hd.P_d, DT) == 0)
    np.testing.assert_allclose(
        compensation_gains(Ad, Bd, 2 * G, Q_TRACK, 1.0, hd.P_d, DT), 2 * Kc, rtol=1e-9, atol=1e-12
    )
    c = np.array([0.05, -0.02])
    best = _cost(Ad, Bd, G, K, Kc, c, Q_TRACK, 1.0, hd.P_d)
    assert best < 0.5 * _cost(Ad, Bd, G, K, 0 * Kc, c, Q_TRACK, 1.0, hd.P_d)
    rng = np.random.default_rng(0)
    for _ in range(3):  # any other gain on c does worse (J is quadratic with its minimum there)
        d = rng.normal(size=Kc.shape) * 0.05 * np.abs(Kc).max()
        assert _cost(Ad, Bd, G, K, Kc + d, c, Q_TRACK, 1.0, hd.P_d) > best


def test_the_design_file_carries_adaptive_tracking_and_old_hashes_stay(tmp_path):
    """Adaptive tracking's fields are written only with parameter_directions > 0 (and the bound
    only when set), so the designs without them keep the hashes they had before they existed."""
    tube = load_design("tube")
    assert not tube.estimator.adaptive
    assert "parameter_directions" not in tube.as_dict()["estimator"]
    assert tube.content_hash() == "7a00e64a66739c69"  # as before adaptive tracking existed
    d = tube.with_values({"estimator.parameter_directions": 6, "estimator.parameter_level": 0.04})
    assert d.estimator.parameter_directions == 6 and d.estimator.parameter_level == 0.04
    assert d.content_hash() != tube.content_hash()
    d.to_toml(tmp_path / "b.toml")
    assert load_design(tmp_path / "b.toml") == d
    # off again: the level is kept but does not count
    off = d.with_values({"estimator.parameter_directions": 0})
    assert off.content_hash() == tube.content_hash()
    adaptive = load_design("adaptive")
    unbounded = adaptive.with_values({"estimator.parameter_bound": 0.0})
    assert "parameter_bound" not in unbounded.as_dict()["estimator"]
    bounded = adaptive.with_values({"estimator.parameter_bound": 0.07})
    bounded.to_toml(tmp_path / "c.toml")
    assert load_design(tmp_path / "c.toml").estimator.parameter_bound == 0.07
    assert len({unbounded.content_hash(), bounded.content_hash()}) == 2


def test_the_projection_keeps_the_estimate_in_its_ball_and_its_direction():
    n, nd = 4, 2

    def tables(bound):
        return AdaptiveTables(
            np.eye(18)[:, :nd], np.zeros((n, 7, nd)), np.zeros((n, nd)),
            np.zeros((n, NE + nd, 3)), bound,
        )  # fmt: skip

    out = np.array([0.3, -0.4])  # |c| = 0.5
    p = tables(0.1).project(out)
    assert np.linalg.norm(p) == pytest.approx(0.1, rel=1e-15)
    np.testing.assert_allclose(p, out / 5, rtol=1e-15)  # the nearest point of the ball
    inside = np.array([0.06, 0.07])
    assert tables(0.1).project(inside) is inside
    assert tables(0.0).project(out) is out  # no bound
    assert tables(0.0).bound == 0.0 and tables(0.1).n_dir == nd


def test_the_feedforward_leads_the_drive_s_lag_by_its_derivative(swing):
    """u* + tau du*/dt through a first-order lag tau gives back u* to O(tau^2 d2u*/dt2)."""
    from rdip.feedback.schedule import _lead

    traj = swing[0]
    t = np.arange(int(round(traj.T / DT)) + 1) * DT
    tau = 0.003
    assert np.array_equal(_lead(traj, t, 0.0, DT), traj.input(t))
    cmd = _lead(traj, t, tau, DT)
    a = np.empty_like(cmd)  # the drive: da/dt = (cmd - a) / tau, exact over each held sample
    a[0] = traj.input(t[:1])[0]
    decay = np.exp(-DT / tau)
    for k in range(t.size - 1):
        a[k + 1] = cmd[k] + (a[k] - cmd[k]) * decay
    u = traj.input(t)
    lagged = np.empty_like(a)
    lagged[0] = u[0]
    for k in range(t.size - 1):
        lagged[k + 1] = u[k] + (lagged[k] - u[k]) * decay
    inner = slice(100, -100)
    assert np.abs(a - u)[inner].max() < 0.25 * np.abs(lagged - u)[inner].max()
    d = load_design("tube")
    assert "drive_lag" not in d.as_dict()["controller"]
    led = d.with_values({"controller.drive_lag": tau})
    assert led.as_dict()["controller"]["drive_lag"] == tau
    assert led.content_hash() != d.content_hash()


def test_the_bound_keeps_an_unknown_delay_from_running_the_estimate_off():
    """Transition 3 behind 10 ms of command delay the controller does not know of (the
    robustness benchmark's delay axis, on its plant): the filter reads the delay as parameter
    errors and, unbounded, its estimate runs to |c| > 0.3 and the compensation leaves the
    pendulums several times further from their targets in the judged last second than with
    the estimate bounded at |c| <= 0.2, which stays inside the success band; without the
    delay the bound changes nothing that matters."""
    from rdip.design.apply import adaptive_settings, holds_for
    from rdip.experiment.flight.loop import run_experiment, transition_metrics
    from rdip.experiment.studies.robustness_axes import base_profile
    from rdip.feedback.controller import TransitionController
    from rdip.feedback.schedule import ScheduleOptions, build_schedule
    from rdip.feedforward.catalogue import Catalogue, load_catalogue
    from rdip.feedforward.pipeline import SolverSettings, solve_transition
    from rdip.feedforward.problem import TransitionProblem
    from rdip.rig.kinds import make_plant

    tr = load_catalogue().get(3)
    sol = solve_transition(TransitionProblem(tr, PARAMS), SolverSettings(starts=1))
    assert sol.verification.passed
    one = Catalogue("one", (tr,), "test")
    adaptive = load_design("adaptive")
    err, peak = {}, {}
    for bound in (0.0, 0.2):
        d = replace(adaptive, estimator=replace(adaptive.estimator, parameter_bound=bound))
        sch = build_schedule(one, {3: sol.trajectory}, PARAMS, holds=holds_for(d, PARAMS), first_start=2.0, options=ScheduleOptions(rate_noise=d.estimator.rate_noise, adaptive=adaptive_settings(d), drive_lag=d.controller.drive_lag))  # fmt: skip
        for delay in (0, 10):
            profile = replace(base_profile(), extra_delay_steps=delay)
            ctl = TransitionController(sch, delay_steps=profile.delay_steps)
            estimates = record_estimates(ctl)
            plant = make_plant("builtin", PARAMS, profile, tr.x0, np.random.default_rng(0))
            log = run_experiment(sch, plant, ctl, profile)
            (m,) = transition_metrics(log, sch)
            err[bound, delay] = float(m["last_second_max_error_rad"])
            peak[bound, delay] = max(float(np.linalg.norm(c)) for c in estimates)
    assert peak[0.0, 10] > 0.3 and peak[0.2, 10] <= 0.2 * (1 + 1e-12), peak
    assert err[0.2, 10] < 0.05 and err[0.0, 10] > 2 * err[0.2, 10], err
    assert abs(err[0.2, 0] - err[0.0, 0]) < 0.01, err
