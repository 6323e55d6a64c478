"""Coulomb friction in the holds (rdip.feedback.friction): the terms are the model's friction
torque and the hold's own metric; the estimate's update rules; on the two-transition tour the
compensation keeps the EP3 hold inside the success band at a friction whose limit cycle leaves
it without, and the estimate finds the plant's friction; the design key."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rdip.core.equilibria import equilibrium_by_name
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import COULOMB_RATE, dynamics
from rdip.core.param_ranges import gravity_torque
from rdip.core.params import Params
from rdip.design.file import load_design
from rdip.feedback.friction import (
    FRICTION_FORGET,
    FRICTION_GATE,
    FRICTION_WIDTH,
    friction_command,
    friction_update,
    hold_friction_terms,
)
from rdip.feedback.hold import hold_gains


@pytest.fixture(scope="module")
def ep3_hold():
    d = load_design("adaptive")
    return hold_gains(equilibrium_by_name("EP3"), Params(), d.hold.Q, d.hold.R)


def test_the_terms_are_the_models_friction_torque(ep3_hold):
    """A friction fc in joint 2 changes the model's pendulum accelerations by E fc (at a rate
    far beyond the Coulomb law's regularisation); a rate correction of E fc dt reads back as fc."""
    p0 = Params()
    fc = 1e-3  # N m
    x = np.zeros(7)
    x[5] = 100 * COULOMB_RATE  # tanh = 1 to 1e-80
    dx = dynamics(x, 0.0, dataclasses.replace(p0, fc2=fc)) - dynamics(x, 0.0, p0)
    assert np.allclose(dx[[0, 1, 2, 3, 6]], 0.0)
    E = dx[4:6] / fc
    a_alpha, a_beta, _ = hold_friction_terms(ep3_hold, p0, 1.0, SAMPLE_PERIOD)
    corr = E * fc * SAMPLE_PERIOD
    assert a_alpha * corr[0] + a_beta * corr[1] == pytest.approx(fc, rel=1e-9)


def test_the_compensation_is_the_holds_best_offset_of_the_torque(ep3_hold):
    """At scale 1 the compensation u minimises |B u + E tau|_P, the hold's Riccati metric: the
    gradient B'P (B u + E tau) vanishes; the scale multiplies it."""
    p0 = Params()
    fc = 2e-3
    x = np.zeros(7)
    x[5] = 100 * COULOMB_RATE
    E = np.zeros(7)
    E[4:6] = (dynamics(x, 0.0, dataclasses.replace(p0, fc2=fc)) - dynamics(x, 0.0, p0))[4:6]
    terms = hold_friction_terms(ep3_hold, p0, 1.0, SAMPLE_PERIOD)
    u = friction_command(fc, terms, 10 * FRICTION_WIDTH)
    B, P = ep3_hold.B.ravel(), ep3_hold.P_c
    assert abs(B @ P @ (B * u + E)) < 1e-9 * abs(B @ P @ E)
    assert hold_friction_terms(ep3_hold, p0, 3.0, SAMPLE_PERIOD)[2] == pytest.approx(3 * terms[2])


def test_the_estimate_counts_moving_samples_with_the_rates_sign_and_stays_at_or_above_zero():
    terms = (2.0, 3.0, 1.0)
    corr = (0.1, 0.2)  # inst = 0.8 N m moving forwards
    assert friction_update(0.5, terms, *corr, FRICTION_GATE / 2) == 0.5  # below the gate
    up = friction_update(0.5, terms, *corr, 2 * FRICTION_GATE)
    assert up == pytest.approx((1 - FRICTION_FORGET) * 0.5 + FRICTION_FORGET * 0.8)
    down = friction_update(0.5, terms, *corr, -2 * FRICTION_GATE)
    assert down == pytest.approx((1 - FRICTION_FORGET) * 0.5 - FRICTION_FORGET * 0.8)
    assert friction_update(0.0, terms, *corr, -2 * FRICTION_GATE) == 0.0  # never below zero
    # the compensation follows the rate's sign, linearly below the width
    assert friction_command(2.0, terms, 5 * FRICTION_WIDTH) == 2.0
    assert friction_command(2.0, terms, -FRICTION_WIDTH / 2) == -1.0


def _fly(res, schedule, profile):
    from rdip.experiment.flight.loop import run_experiment, transition_metrics
    from rdip.feedback.controller import TransitionController
    from rdip.rig.kinds import make_plant
    from rdip.rig.plant import perturbed_params

    rng = np.random.default_rng(res.seed)
    pp = perturbed_params(res.params, profile.mismatch, rng)
    ctl = TransitionController(schedule, delay_steps=profile.delay_steps)
    estimate = []
    step = ctl.step

    def logged(k, y):
        u = step(k, y)
        estimate.append(ctl.friction)
        return u

    ctl.step = logged
    plant = make_plant("builtin", pp, profile, schedule.phases[0].x_ref[0], rng)
    log = run_experiment(schedule, plant, ctl, profile)
    return log, transition_metrics(log, schedule), np.array(estimate)


def test_the_compensation_holds_the_ep3_hold_in_a_friction_it_cycles_without(two_transition):
    """0.7 % of pendulum 2's gravity torque as Coulomb friction in joint 2, on the tour
    EP0 -> EP3 -> EP0 (transitions 11, 12): without the compensation (the same gains, the
    holds' friction terms removed) the EP3 hold after transition 11 runs the stick-slip limit
    cycle and ends outside the 0.05 rad band; with it, the hold stays inside, and the
    estimate is the plant's friction to within 0.4 .. 1.1 x."""

    res = two_transition("adaptive")[0]
    holds = [ph for ph in res.schedule.phases if ph.kind == "hold"]
    assert all(ph.friction is not None for ph in holds)
    fc2 = 0.007 * gravity_torque(res.params, "2")
    profile = dataclasses.replace(res.profile, coulomb=(0.0, fc2))
    off = dataclasses.replace(
        res.schedule,
        phases=tuple(dataclasses.replace(ph, friction=None) for ph in res.schedule.phases),
    )
    log, metrics, est = _fly(res, res.schedule, profile)
    _, metrics_off, est_off = _fly(res, off, profile)
    ep3 = res.schedule.phases[2]
    assert ep3.kind == "hold" and ep3.equilibrium.name == "EP3"
    end = ep3.start + ep3.n
    judged = est[end - 1000 : end].mean()  # the estimate over the hold's judged last second
    err = metrics[0]["last_second_max_error_rad"]
    err_off = metrics_off[0]["last_second_max_error_rad"]
    print(f"\nEP3 hold at 0.7 %: {err:.4f} rad with, {err_off:.4f} without; "
          f"estimate {judged:.2e} N m for {fc2:.2e}")  # fmt: skip
    assert log.fault is None and metrics[0]["success"] and err < 0.05
    assert not metrics_off[0]["success"] and err_off > 1.3 * err
    assert np.all(est_off == 0.0)
    # biased low (docs/reference/feedback.md#coulomb-friction-in-the-holds: once the compensation
    # quiets the cycle, fewer and slower samples pass the gate); measured 0.67 x
    assert 0.4 * fc2 < judged < 1.1 * fc2


def test_without_friction_the_estimate_stays_small_and_the_flight_unchanged(two_transition):
    """On the rig without Coulomb friction (but with its +-3 % parameter mismatch, which the
    rate corrections also show) the estimate stays below 0.3 % of pendulum 2's gravity torque
    and both transitions succeed."""

    res = two_transition("adaptive")[0]
    assert res.profile.coulomb == (0.0, 0.0)
    log, metrics, est = _fly(res, res.schedule, res.profile)
    assert all(m["success"] for m in metrics) and log.fault is None
    assert est.max() < 0.003 * gravity_torque(res.params, "2")  # measured 0.18 %


def test_no_static_feedback_holds_ep3_both_with_joint_2_free_and_stuck():
    """Why the hold needs the compensation rather than other weights: a joint 2 that sticks
    makes the pendulums one rigid body (beta fixed), and no state feedback u = -K x (7 states,
    any K) makes both the free and the stuck EP3 closed loops stable. For one input the
    characteristic polynomial of A - B K is affine in K, and a stable polynomial has positive
    coefficients: the linear program asking that of both has no solution (the arm-position
    coefficients need opposite signs of K). The paper's and the default hold are each stable
    free and unstable stuck."""
    import casadi as ca
    from scipy.optimize import linprog

    from rdip.core.model import linearize, pendulum_terms

    p0 = Params()
    ep = equilibrium_by_name("EP3")
    A, B = linearize(ep.state[:7], 0.0, p0)
    x, u = ca.SX.sym("x", 7), ca.SX.sym("u")
    M, n, d = pendulum_terms(x, ca.DM(p0.vector()))
    # stuck: beta_ddot = 0, and the first row of n u + M q_ddot + d = 0 gives alpha_ddot
    f = ca.vertcat(x[3], x[4], 0, u, -(n[0] * u + d[0]) / M[0, 0], 0, x[0])
    keep = [0, 1, 3, 4, 6]  # beta and beta_dot are constants of the stuck motion
    As = np.array(ca.Function("A", [x, u], [ca.jacobian(f, x)])(ep.state, 0))[np.ix_(keep, keep)]
    Bs = np.array(ca.Function("B", [x, u], [ca.jacobian(f, u)])(ep.state, 0))[keep]

    def affine(A, B, cols):
        """(c0, C): the coefficients (but the leading 1) of det(sI - A + B K) = c0 + C k."""
        c0 = np.poly(A)[1:]
        C = np.zeros((len(c0), 7))
        for i, col in enumerate(cols):
            e = np.zeros((1, A.shape[0]))
            e[0, i] = 1.0
            C[:, col] = np.poly(A - B.reshape(-1, 1) @ e)[1:] - c0
        return c0, C

    cf, Cf = affine(A, B.ravel(), range(7))
    cs, Cs = affine(As, Bs.ravel(), keep)
    eps = 1e-6
    lp = linprog(
        np.zeros(7),
        A_ub=np.vstack([-Cf, -Cs]),
        b_ub=np.concatenate([cf - eps, cs - eps]),
        bounds=[(-1e7, 1e7)] * 7,
    )
    assert lp.status == 2  # infeasible
    for name in ("paper", "adaptive"):
        d = load_design(name)
        K = hold_gains(ep, p0, d.hold.Q, d.hold.R).K_c
        assert np.linalg.eigvals(A - B @ K).real.max() < 0
        assert np.linalg.eigvals(As - Bs.reshape(-1, 1) @ K[:, keep]).real.max() > 10.0
