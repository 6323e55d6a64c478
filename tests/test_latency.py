"""The latency estimate (rdip.feedback.latency): it finds the latency of an arm that applies the
commands late, from the encoder alone; it stays put without excitation; with it the controller
flies a latency that loses the transitions without it; the design key that asks for it (its
bad values: tests/test_design.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rdip.core.hardware import ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.feedback.latency import MAX_LATENCY, LatencyEstimate
from rdip.feedback.supervisor import ArmMonitor


def arm_flight(latency: int, n: int, rng, amplitude: float = 30.0, lag: float = 0.0):
    """Feed an ArmMonitor (computation delay 1) the quantised theta of an arm whose
    acceleration is the command applied 1 + `latency` samples late (through a first-order lag
    of `lag` s), the commands a random walk of `amplitude` rad/s^2; the estimate after each
    sample."""
    arm = ArmMonitor(1)
    est = LatencyEstimate(MAX_LATENCY)
    dt, q = SAMPLE_PERIOD, ENCODER_RESOLUTION[0]
    sent = [0.0] * (MAX_LATENCY + 2)
    theta = w = a = 0.0
    u = 0.0
    out = []
    for k in range(n):
        arm.observe(k, round(theta / q) * q)
        out.append(est.update(arm))
        u = float(np.clip(u + rng.normal(0.0, amplitude * 0.1), -amplitude, amplitude))
        arm.command(k, u)
        sent.append(u)
        applied = sent[-2 - latency]  # the command of step k - latency, over [k+1, k+2)
        a = applied if lag == 0 else a + (applied - a) * dt / lag
        theta += w * dt + 0.5 * a * dt * dt
        w += a * dt
    return np.array(out)


@pytest.mark.parametrize("latency", [0, 4, 12, 20])
def test_the_estimate_finds_the_latency_of_the_arm(latency):
    est = arm_flight(latency, 1500, np.random.default_rng(latency))
    assert est[-1] == latency
    # found within the first half second of motion (the windows fill in 91 samples)
    assert np.all(est[500:] == latency), np.unique(est[500:])


def test_a_first_order_lag_reads_as_about_its_time_constant():
    """The drive's lag delays the rate change as a latency of about tau would: the controller
    takes it off (Schedule.latency_offset, the design's drive lag) before predicting."""
    est = arm_flight(0, 1500, np.random.default_rng(3), lag=0.003)
    assert 2 <= est[-1] <= 4


def test_without_excitation_the_estimate_stays_where_it_is():
    """At rest the scores are all zero: no latency is better than another, and the estimate
    does not move (the switch needs half the current score)."""
    est = arm_flight(7, 1500, np.random.default_rng(0), amplitude=0.0)
    assert np.all(est == 0)


@pytest.mark.parametrize("n_max", [0, MAX_LATENCY + 1])
def test_an_estimate_beyond_the_arm_monitors_windows_is_refused(n_max):
    with pytest.raises(ValueError, match="n_max"):
        LatencyEstimate(n_max)


def test_with_the_estimate_the_controller_flies_a_latency_it_loses_without(two_transition):
    """16 ms of command latency the controller was not told of, on the two-transition tour
    (transitions 11, 12: without the estimate, 11 is lost from 14 ms and 12 from 13 ms in the
    benchmark). The same gains and tables with the estimate switched off lose it; with it,
    both transitions end in the success band, the estimate at the latency plus the lag's."""
    from rdip.experiment.flight.loop import run_experiment, transition_metrics
    from rdip.feedback.controller import TransitionController
    from rdip.rig.kinds import make_plant
    from rdip.rig.plant import perturbed_params

    res = two_transition("adaptive")[0]
    profile = dataclasses.replace(res.profile, extra_delay_steps=16)
    results = {}
    for name, sch in (
        ("with", res.schedule),
        ("without", dataclasses.replace(res.schedule, latency_max=0)),
    ):
        rng = np.random.default_rng(res.seed)
        pp = perturbed_params(res.params, profile.mismatch, rng)
        ctl = TransitionController(sch, delay_steps=profile.delay_steps)
        plant = make_plant("builtin", pp, profile, sch.phases[0].x_ref[0], rng)
        log = run_experiment(sch, plant, ctl, profile)
        results[name] = (log, [m["success"] for m in transition_metrics(log, sch)], ctl)
    log, ok, ctl = results["with"]
    assert ok == [True, True] and log.fault is None
    assert 17 <= ctl.latency_estimate <= 20  # 16 samples + ~3 of the lag
    assert ctl.latency == ctl.latency_estimate - 3
    log, ok, _ = results["without"]
    assert not all(ok)
