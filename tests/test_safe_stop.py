"""The safe stop (rdip.feedback.controller, docs/reference/reliability.md): the brake law on its own
against its braking distance and time, every fault-injection case of rdip.rig.faults (the
supervisor's reaction, peak |theta| within the limit + margin, the arm at rest within the stated
time), the run's fault record in summary.json, the schedule refusing another transition's
trajectory, `rdip faults`, and fault-free flights unchanged by the new checks."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.core.params import Params
from rdip.experiment.flight.loop import FAULT_MODES, MODES, run_experiment, transition_metrics
from rdip.experiment.studies import faults as FC
from rdip.feedback import controller as C
from rdip.feedback import supervisor as S
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import ScheduleError, build_schedule
from rdip.feedback.supervisor import (
    BRAKE_TAU,
    ENCODER_GATE,
    REST_RATE,
    REST_SAMPLES,
    brake_distance,
    brake_time,
)
from rdip.feedforward.catalogue import Catalogue, load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.verify import Tolerances
from rdip.rig import faults as F
from rdip.rig.plant import PROFILES, Plant, perturbed_params
from rdip.rig.simulated import SimulatedRig

PARAMS = Params()
CAT = load_catalogue()
DT = 1e-3
FAULT, BRAKE, STOPPED = (MODES.index(m) for m in ("fault", "brake", "stopped"))
# The quick solves of the shared two-transition run (tests/support.py).
LOOSE = SolverSettings(
    explore=("hermite-simpson",),
    starts=0,
    tol=Tolerances(dynamics_tol=2e-3, window_tol=2e-3),
    search="full",
)


@pytest.fixture(scope="module")
def tour(two_transition):
    """(RunResult, folder) of the shared EP0 -> EP3 -> EP0 run (transitions 11 and 12)."""
    return two_transition()


@pytest.fixture(scope="module")
def trajectories(tour):
    res, _ = tour
    return {it.stored.number: it.stored.knots for it in res.items}


def _solve(params: Params) -> dict:
    from rdip.feedforward.batch import solve_transitions

    items = solve_transitions([CAT.get(11)], params, LOOSE, None, 1, progress=lambda m: None)
    return {it.stored.number: it.stored.knots for it in items}


# ---- the brake law on its own -----------------------------------------------------------------


def test_braking_distance_and_time_follow_the_law():
    """u = -clip(w / tau, -u_max, u_max) on theta_ddot = u: at u_max down to the knee u_max tau,
    exponential below; distance and time from the closed forms, continuous at the knee."""
    u_max, tau = 50.0, BRAKE_TAU
    knee = u_max * tau
    assert brake_distance(0.5, u_max, tau, latency=0.0) == pytest.approx(0.5 * tau)
    assert brake_distance(6.0, u_max, tau, latency=0.0) == pytest.approx(
        36 / 100 + u_max * tau**2 / 2
    )
    for w in (knee * (1 - 1e-9), knee * (1 + 1e-9)):
        assert brake_distance(w, u_max, tau, latency=0.0) == pytest.approx(knee * tau, rel=1e-6)
        assert brake_time(w, u_max, tau) == pytest.approx(tau * np.log(knee / REST_RATE), rel=1e-6)
    assert brake_distance(-6.0, u_max, tau) == -brake_distance(6.0, u_max, tau)
    assert brake_time(6.0, u_max, tau) == pytest.approx((6.0 - knee) / u_max + tau * np.log(20))
    assert brake_time(0.01, u_max, tau) == 0.0
    # A latency at the present acceleration first: the brake starts from w + a L.
    d = brake_distance(6.0, u_max, tau, latency=0.004, accel=50.0)
    w_b = 6.0 + 50.0 * 0.004
    assert d == pytest.approx(6.0 * 0.004 + 25.0 * 0.004**2 + w_b**2 / 100 + u_max * tau**2 / 2)


def brake_flight(profile_name: str, w0: float, seconds: float = 2.0):
    """The EP0 hold (pendulums hanging) on a rig whose arm starts at w0 rad/s, with an alpha
    encoder glitch at step 110 (just after the estimator's warm-up) that faults the
    supervisor: the brake takes the arm from whatever rate the hold left it at."""
    prof = PROFILES[profile_name]
    tr = CAT.get(1)  # starts at EP0
    traj = _line(tr)
    s = build_schedule(
        Catalogue("one", (tr,), "test"),
        {1: traj},
        PARAMS,
        quantised=prof.quantise,
        first_start=seconds,
    )
    s = dataclasses.replace(s, n_steps=round(seconds / DT), _index=s._index[: round(seconds / DT)])
    rng = np.random.default_rng(5)
    x0 = tr.x0.copy()
    x0[3] = w0
    plant = F.EncoderJump(
        SimulatedRig(perturbed_params(PARAMS, prof.mismatch, rng), prof, x0, rng), 110, "alpha", 300
    )
    ctl = TransitionController(s, delay_steps=prof.delay_steps)
    return run_experiment(s, plant, ctl, prof), s, prof


def _line(tr) -> Trajectory:
    """A straight line from the transition's start to its end (only its hold is flown)."""
    t = np.linspace(0.0, tr.T, 11)
    x = tr.x0 + (t / tr.T)[:, None] * (tr.xT - tr.x0)
    return Trajectory.from_knots("hermite-simpson", t, x, np.zeros(11), PARAMS, u_mid=np.zeros(10))


@pytest.mark.parametrize("profile", ["ideal", "rig"])
@pytest.mark.parametrize("w0", [1.0, 4.0, -8.0])
def test_the_brake_stops_the_arm_as_its_law_says_without_exceeding_u_max(profile, w0):
    log, s, prof = brake_flight(profile, w0)
    ph = s.phases[0]
    k_f = int(np.flatnonzero(np.isin(log.mode, FAULT_MODES))[0])
    assert 110 <= k_f <= 112  # the glitch, found after the warm-up
    w_f = log.x_true[k_f, 3]
    assert abs(w_f) > 0.5  # the hold left the arm turning: something to brake
    f = log.fault
    assert f["arm_rate_source"] == "theta encoder"  # the glitch was alpha's
    assert f["arm_rate_at_fault_rad_s"] == pytest.approx(w_f, abs=0.05)
    k_rest = int(round(f["at_rest_s"] / DT))
    # Never beyond the phase's limit; no chattering: the brake never reverses.
    u = log.u[k_f:k_rest]
    assert np.abs(log.u[k_f:]).max() <= ph.u_max
    assert np.all(u * np.sign(w_f) <= 1.0)  # opposes the motion (1 rad/s^2 of quantisation)
    # When: the law's time, plus the delay and the drive's lag, plus REST_SAMPLES to confirm.
    t_law = brake_time(w_f, ph.u_max, BRAKE_TAU)
    t_rest = (k_rest - k_f) * DT
    slack = (prof.delay_steps + REST_SAMPLES + 1) * DT + prof.lag
    assert t_law - 0.005 <= t_rest <= t_law + slack
    # Where: the law's distance after the latency of the delay and the lag.
    latency = prof.delay_steps * DT + prof.lag
    expect = brake_distance(w_f, ph.u_max, BRAKE_TAU, latency=latency, accel=log.u_actual[k_f])
    travel = log.x_true[k_rest, 0] - log.x_true[k_f, 0]
    assert travel == pytest.approx(expect, abs=0.01 + 0.02 * abs(expect))
    # At rest, and it stays at rest: u = 0, the drive off (u_actual decays to 0 with the lag).
    assert np.abs(log.x_true[k_rest:, 3]).max() < REST_RATE
    np.testing.assert_array_equal(log.u[k_rest:], 0.0)
    assert np.all(log.mode[k_rest:] == STOPPED) and np.all(log.mode[k_f + 1 : k_rest] == BRAKE)
    assert abs(log.u_actual[-1]) < 1e-6


# ---- every fault case -------------------------------------------------------------------------

# What each case must show on transition 11 (rig profile, seed 1): 'detect' the reason's words
# and the largest reaction [ms], or None when the controller must ride it through; 'source' the
# start of the brake's arm-rate source.
EXPECT = {
    "none": {"detect": None},
    "theta-jump": {"detect": ("theta encoder reads", 2), "source": "dead reckoning"},
    "alpha-jump": {"detect": ("alpha encoder reads", 2), "source": "theta encoder"},
    "beta-jump": {"detect": ("beta encoder reads", 2), "source": "theta encoder"},
    # Below the gate: the upright hold balances to the offset reading and the arm runs away,
    # until the braking look-ahead stops it.
    "beta-small-jump": {"detect": ("could not be braked", 3000), "source": "theta encoder"},
    "theta-frozen": {"detect": ("theta encoder", 5), "source": "dead reckoning"},
    "alpha-frozen": {"detect": ("", 1000), "source": "theta encoder"},
    "beta-frozen": {"detect": ("", 1000), "source": "theta encoder"},
    "theta-frozen-hold": {"detect": ("frozen encoder", 3000), "source": "dead reckoning"},
    "alpha-frozen-hold": {"detect": ("", 3000), "source": "theta encoder"},
    "dropped-measurement": {"detect": None},
    "dropped-command": {"detect": None},
    # The drive at 25 %: found by the drive check, latency-tolerant (up to 20 ms later for it).
    "saturation": {"detect": ("does not deliver", 600), "source": "theta encoder"},
    "params-off": {"detect": "either"},
    "wrong-trajectory": {"refused": True},
}


def test_every_case_has_an_expectation():
    assert set(EXPECT) == {c.name for c in FC.FAULT_CASES}


@pytest.fixture(scope="module")
def reference_flight(trajectories):
    return FC.fly_fault_case(FC.fault_case("none"), CAT, 11, trajectories, PARAMS)


@pytest.mark.parametrize("name", [c.name for c in FC.FAULT_CASES])
def test_fault_case(name, trajectories, reference_flight):
    case = FC.fault_case(name)
    want = EXPECT[name]
    res = FC.fly_fault_case(case, CAT, 11, trajectories, PARAMS, solve=_solve, keep_log=True)
    assert res.problems == [], res.problems
    if want.get("refused"):
        assert res.refused.startswith("transition 11: its trajectory starts at")
        assert "another transition's trajectory" in res.refused
        assert res.verdict == "refused before flying"
        return
    log = res.log
    peak_from = round(res.injected_s / DT) if res.injected_s is not None else 0
    assert res.peak_abs_theta_rad == np.abs(log.x_true[peak_from:, 0]).max()
    assert res.peak_abs_theta_rad <= res.theta_limit_rad
    detect = want["detect"]
    if detect is None or (detect == "either" and res.detected_s is None):
        # Rode through: no fault mode, the transition succeeded, tracking as without a fault.
        assert res.detected_s is None and log.fault is None
        assert not np.any(np.isin(log.mode, FAULT_MODES))
        assert res.success
        ref = reference_flight
        if case.kind in ("none", "plant") and name != "saturation":
            assert res.max_alpha_error_rad <= ref.max_alpha_error_rad + 0.01
            assert res.max_beta_error_rad <= ref.max_beta_error_rad + 0.01
        return
    assert res.detected_s is not None, "the supervisor never faulted"
    if detect != "either":
        words, within_ms = detect
        assert words in res.reason
        assert 0 <= res.reaction_ms <= within_ms
        assert res.arm_rate_source.startswith(want["source"])
    # The safe stop: fault, brake, stopped; |u| <= u_max; at rest within the stated bound and
    # still at rest (true arm rate) when the flight ends.
    k_f, k_rest = round(res.detected_s / DT), round(res.at_rest_s / DT)
    assert log.mode[k_f] == FAULT and np.all(log.mode[k_f + 1 : k_rest] == BRAKE)
    assert np.all(log.mode[k_rest:] == STOPPED)
    assert not np.any(np.isin(log.mode[:k_f], FAULT_MODES))
    assert np.abs(log.u[k_f:]).max() <= res.brake_u_max
    np.testing.assert_array_equal(log.u[k_rest:], 0.0)
    assert res.rest_after_s <= FC.STOP_BOUND_S
    assert np.abs(log.x_true[k_rest:, 3]).max() <= FC.RESIDUAL_RATE
    assert log.fault["peak_abs_theta_after_fault_rad"] <= log.fault["theta_limit_rad"]


def test_a_frozen_theta_encoder_is_never_trusted_again(trajectories):
    """The frozen encoder reads still: the brake must not believe the arm is at rest. It
    reckons the arm from the commands to the end, and the arm really stops."""
    res = FC.fly_fault_case(
        FC.fault_case("theta-frozen"), CAT, 11, trajectories, PARAMS, keep_log=True
    )
    assert res.arm_rate_source == "dead reckoning"
    k_f = round(res.detected_s / DT)
    assert abs(res.log.x_true[k_f, 3]) > 2.0  # it was turning fast when found
    assert res.residual_rate_rad_s < FC.RESIDUAL_RATE


def test_after_a_theta_jump_the_encoder_is_trusted_again(trajectories):
    res = FC.fly_fault_case(FC.fault_case("theta-jump"), CAT, 11, trajectories, PARAMS)
    assert res.arm_rate_source == "dead reckoning, then theta encoder again"
    assert res.residual_rate_rad_s < REST_RATE


def test_plant_fault_wrappers_are_plants_and_act_from_their_step():
    prof = PROFILES["ideal"]  # exact readings, the command delivered as it is
    x0 = CAT.get(11).x0

    def rig():
        return SimulatedRig(PARAMS, prof, x0, np.random.default_rng(0))

    plants = {
        "jump": F.EncoderJump(rig(), 3, "beta", 7),
        "frozen": F.FrozenEncoder(rig(), 3, "theta"),
        "stale": F.DroppedMeasurement(rig(), 3),
        "lost": F.DroppedCommand(rig(), 3),
        "weak": F.ActuatorSaturation(rig(), 3, 25.0),
        "clean": rig(),
    }
    y = {n: [] for n in plants}
    ua = {n: [] for n in plants}
    for k in range(6):
        for n, p in plants.items():
            assert isinstance(p, Plant)
            y[n].append(p.measure())
            p.step(10.0 * (k + 1))
            ua[n].append(p.u_actual)
    y = {n: np.array(v) for n, v in y.items()}
    clean = y["clean"]
    jump = y["jump"] - clean
    np.testing.assert_array_equal(jump[:3], 0.0)
    np.testing.assert_allclose(jump[3:, 2], 7 * ENCODER_RESOLUTION[2], rtol=1e-12)
    np.testing.assert_array_equal(jump[:, :2], 0.0)
    frozen = y["frozen"]
    assert np.all(frozen[3:, 0] == clean[2, 0]) and np.all(np.diff(clean[2:, 0]) > 0)
    np.testing.assert_array_equal(frozen[:, 1:], clean[:, 1:])
    np.testing.assert_array_equal(y["stale"][3], clean[2])
    np.testing.assert_array_equal(np.delete(y["stale"], 3, 0), np.delete(clean, 3, 0))
    # The lost command: the drive held step 2's 30 over step 3 instead of 40, then obeyed.
    assert (
        ua["lost"]
        == [10.0, 20.0, 30.0, 30.0, 50.0, 60.0]
        == [*ua["clean"][:3], 30.0, *ua["clean"][4:]]
    )
    # The weak drive: from step 3 on at most 25 rad/s^2.
    assert ua["weak"] == [10.0, 20.0, 30.0, 25.0, 25.0, 25.0]
    with pytest.raises(ValueError, match="encoder"):
        F.EncoderJump(rig(), 0, "gamma", 1)


# ---- the run's fault record -------------------------------------------------------------------


def test_summary_records_the_safe_stop_and_the_run_folder_keeps_it(tour, tmp_path):
    from rdip.experiment.records import layout as rf
    from rdip.experiment.tour.run import summary_dict, summary_text, write_run

    res, _ = tour
    s = res.schedule
    k_inj = FC.injection_step(s, 11)
    rng = np.random.default_rng(res.seed)
    plant = SimulatedRig(res.plant_params, res.profile, CAT.get(11).x0, rng)
    plant = F.EncoderJump(plant, k_inj, "beta", 200)
    ctl = TransitionController(s, delay_steps=res.profile.delay_steps)
    log = run_experiment(s, plant, ctl, res.profile)
    faulted = dataclasses.replace(res, log=log, metrics=transition_metrics(log, s))
    f = summary_dict(faulted)["fault"]
    k_f = int(np.flatnonzero(log.mode == FAULT)[0])
    k_rest = int(np.flatnonzero(log.mode == STOPPED)[0])
    assert f["time_s"] == pytest.approx(k_f * DT) and k_f - k_inj <= 2
    assert "beta encoder" in f["reason"] and f["reason"] == log.fault_reason
    assert f["brake_start_s"] == pytest.approx((k_f + 1) * DT)  # the rig's one-sample delay
    assert f["at_rest_s"] == pytest.approx(k_rest * DT)
    assert f["peak_abs_theta_after_fault_rad"] == pytest.approx(np.abs(log.x_true[k_f:, 0]).max())
    assert f["peak_abs_theta_after_fault_rad"] <= f["theta_limit_rad"]
    assert f["phase"] == "transition 11"
    assert not faulted.success and not any(m["success"] for m in faulted.metrics)
    text = summary_text(faulted)
    assert "FAULT: transition 11: the beta encoder" in text.splitlines()[0]
    assert f"at rest at t = {k_rest * DT:.3f} s" in text
    out = tmp_path / "run"
    write_run(out, faulted)
    summary = json.loads((out / rf.SUMMARY).read_text())
    assert summary["fault"] == json.loads(json.dumps(f))
    assert json.loads((out / rf.MODES_JSON).read_text())["mode"] == list(MODES)
    mode = np.loadtxt(out / rf.EXPERIMENT, delimiter=",", skiprows=1, usecols=1)
    assert set(np.unique(mode)) == {0, 1, FAULT, BRAKE, STOPPED}


# ---- the schedule refuses another transition's trajectory -------------------------------------


def test_the_schedule_refuses_another_transitions_trajectory(trajectories):
    two = Catalogue("EP0-EP3-EP0", (CAT.get(11), CAT.get(12)), "test")
    build_schedule(two, trajectories, PARAMS)  # fits
    with pytest.raises(ScheduleError) as e:
        build_schedule(two, F.swapped_trajectory(trajectories, 11, 12), PARAMS)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("transition 11: its trajectory starts at (theta, alpha, beta) = ")
    assert "hold EP0 ends at (0.000, -3.142, 0.000)" in msg and "refusing to fly it" in msg
    # Transition 12 in its own slot but 11's in 12's: 11 starts at EP0, where 12 must end.
    with pytest.raises(ScheduleError, match="transition 12: its trajectory starts at"):
        build_schedule(two, F.swapped_trajectory(trajectories, 12, 11), PARAMS)
    # A trajectory that starts right but ends elsewhere (its last knot moved by 0.2 rad).
    t11 = trajectories[11]
    x = t11.x.copy()
    x[-1, 1] += 0.2
    bad = Trajectory.from_knots(t11.kind, t11.t, x, t11.u, PARAMS, u_mid=t11.u_mid)
    with pytest.raises(ScheduleError, match=r"ends at .* but transition 11 \(EP0 -> EP3\) ends"):
        build_schedule(two, {**trajectories, 11: bad}, PARAMS)
    # Whole turns of a pendulum are the same state: accepted (the controller wraps them).
    x = t11.x.copy()
    x[:, 2] += 2 * np.pi
    turned = Trajectory.from_knots(t11.kind, t11.t, x, t11.u, PARAMS, u_mid=t11.u_mid)
    build_schedule(two, {**trajectories, 11: turned}, PARAMS)


# ---- fault-free flights are unchanged ---------------------------------------------------------


def test_the_new_checks_only_watch_a_fault_free_flight(tour):
    """The two-transition tour on the rig: the controller with every encoder check flies
    bit-identically to one without them, and never faults; the supervisor's running arm rate
    is the finite difference written out from the history."""
    res, _ = tour
    s, prof = res.schedule, res.profile
    logs = []
    for gate in (ENCODER_GATE, None):
        rng = np.random.default_rng(res.seed)
        plant = SimulatedRig(res.plant_params, prof, CAT.get(11).x0, rng)
        ctl = TransitionController(s, delay_steps=prof.delay_steps, encoder_gate=gate)
        logs.append(run_experiment(s, plant, ctl, prof))
    a, b = logs
    assert a.fault is None and a.fault_reason is None
    for name in ("y", "x_true", "x_est", "u", "u_actual", "mode"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    # The O(1) running rate against the formula, along the flight.
    ctl = TransitionController(s, delay_steps=prof.delay_steps)
    diffs = []
    for k in range(4000):
        ctl.step(k, a.y[k])
        if k % 97 == 0:
            diffs.append(ctl.arm.rate - ctl.arm.encoder_rate(k))
    assert np.abs(diffs).max() < 1e-9
    # ... and it is the true arm rate to the encoder's resolution over the window.
    assert abs(ctl.arm.rate - a.x_true[3999, 3]) < 2 * ENCODER_RESOLUTION[0] / (20 * DT) + 0.05


# ---- the detectors' false alarms: an unknown drive latency, encoder noise ---------------------

COUNT = float(ENCODER_RESOLUTION[0])  # rad: one theta count


def _fly(tour, wrap=None, seed=None, **change):
    """The two-transition tour on its rig (the run's seed, or `seed` for the encoder noise) with
    the profile's fields `change`d, behind the plant wrapper `wrap(plant)` if given: the log."""
    res, _ = tour
    prof = dataclasses.replace(res.profile, **change)
    rng = np.random.default_rng(res.seed if seed is None else seed)
    plant = SimulatedRig(res.plant_params, prof, CAT.get(11).x0, rng)
    ctl = TransitionController(res.schedule, delay_steps=prof.delay_steps)
    return run_experiment(res.schedule, plant if wrap is None else wrap(plant), ctl, prof)


def _succeeded(tour, log) -> bool:
    return log.fault is None and all(
        m["success"] for m in transition_metrics(log, tour[0].schedule)
    )


def _fastest(tour) -> int:
    """The step where the first transition's reference turns the arm fastest."""
    tr = tour[0].schedule.phases[1]
    return tr.start + int(np.argmax(np.abs(tr.x_ref[: tr.n, 3])))


@pytest.mark.parametrize("change", [{"extra_delay_steps": 15}, {"lag": 0.02}], ids=["delay", "lag"])
def test_a_late_drive_flies_and_a_weak_one_still_faults(tour, change, monkeypatch):
    """15 ms of extra command delay, or a 20 ms actuator lag (the rig's: 3 ms): the drive
    delivers late, and the latency-tolerant drive check lets it fly (the check at latency 0
    alone stopped it); the same drive limited to 25 % of the rig's 120 rad/s^2 is still found
    and braked within the limit."""
    log = _fly(tour, **change)
    assert _succeeded(tour, log), log.fault
    with monkeypatch.context() as m:
        m.setattr(S, "DRIVE_LATENCY", 0)  # the check before: the modelled delay and lag only
        log = _fly(tour, **change)
    assert log.fault is not None and "does not deliver" in log.fault["reason"]
    weak = _fly(tour, accel_limit=0.25 * tour[0].profile.accel_limit, **change)
    reason = weak.fault["reason"]
    assert "does not deliver" in reason and "drive latencies 0-20 ms searched" in reason, reason
    assert weak.fault["peak_abs_theta_after_fault_rad"] <= weak.fault["theta_limit_rad"]


def test_encoder_noise_is_no_fault_and_a_glitch_in_it_is(tour, monkeypatch):
    """Gaussian noise of 10 theta counts (4 of alpha, 2 of beta) on every encoder: three seeded
    tours fly without a fault (the fixed gates stopped every one); a 200-count theta jump in
    that noise is still found on its second sample."""
    noisy = {"noise_std": 10 * COUNT}
    for seed in range(3):
        assert _succeeded(tour, _fly(tour, seed=seed, **noisy)), seed
        with monkeypatch.context() as m:  # the fixed gates
            m.setattr(C, "ENCODER_SIGMAS", 0.0)
            m.setattr(C, "DRIVE_SIGMAS", 0.0)
            assert _fly(tour, seed=seed, **noisy).fault is not None, seed
    at = _fastest(tour)
    log = _fly(tour, lambda p: F.EncoderJump(p, at, "theta", 200), **noisy)
    assert "the theta encoder reads" in log.fault["reason"], log.fault
    assert round(log.fault["time_s"] / DT) - at <= 2
    assert log.fault["peak_abs_theta_after_fault_rad"] <= log.fault["theta_limit_rad"]


class RisingNoise:
    """A plant whose theta encoder gains Gaussian noise rising linearly from 0 to `counts`
    counts std at step `until` (seeded), then a `jump`-count miscount from step `until` on."""

    def __init__(self, plant, counts: float, until: int, jump: int):
        self.plant, self.counts, self.until, self.jump = plant, counts, until, jump
        self.rng, self.k = np.random.default_rng(7), 0

    state = property(lambda self: self.plant.state)
    u_actual = property(lambda self: self.plant.u_actual)

    def measure(self):
        y = self.plant.measure().copy()
        std = self.counts * min(self.k / self.until, 1.0)
        y[0] += self.rng.normal(0.0, std) * COUNT + (
            self.jump * COUNT if self.k >= self.until else 0
        )
        return y

    def step(self, u):
        self.plant.step(u)
        self.k += 1


def test_a_slow_rise_of_the_noise_does_not_hide_a_glitch(tour):
    """The theta noise rises to 13 counts std over 11 s (the gate follows it, no fault), then
    the reading jumps 200 counts: found within 2 samples. Noise beyond the gates' cap (30
    counts) is itself a fault: the gate stops at sqrt(20^2 + (5 x 15)^2) = 78 counts."""
    until = 11000
    log = _fly(tour, lambda p: RisingNoise(p, 13.0, until, 200))
    assert "the theta encoder reads" in log.fault["reason"], log.fault
    assert 0 <= round(log.fault["time_s"] / DT) - until <= 1
    log = _fly(tour, lambda p: RisingNoise(p, 30.0, 100, 0))
    assert (
        "the theta encoder reads" in log.fault["reason"]
        and "(gate 78 counts" in log.fault["reason"]
    )


# ---- rdip faults ------------------------------------------------------------------------------


def test_rdip_faults_prints_and_writes_the_table(tmp_path):
    out = tmp_path / "faults"
    argv = [
        "faults",
        *("--case", "none", "--case", "alpha-jump", "--case", "wrong-trajectory"),
        *("--out", str(out), "--cache", str(tmp_path / "cache")),
        *("--transcription", "hermite-simpson", "--starts", "0", "--tol", "2e-3"),
    ]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = main(argv)
    text = stdout.getvalue()
    assert rc == 0, stderr.getvalue()[-2000:]
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert rows[0].startswith("| fault | injected | detected after [ms] | reason |")
    assert len(rows) == 1 + 3  # the header and the three cases
    assert "| alpha encoder jumps +200 counts |" in rows[2] and "| safe stop |" in rows[2]
    assert rows[3].endswith("| refused before flying |")
    assert (out / "faults.md").read_text().strip() == text.split("\nwrote ")[0].strip()
    records = json.loads((out / "faults.json").read_text())["cases"]
    assert [r["case"] for r in records] == ["none", "alpha-jump", "wrong-trajectory"]
    jump = records[1]
    assert 0 < jump["reaction_ms"] <= 2 and jump["peak_abs_theta_rad"] <= jump["theta_limit_rad"]
    # A bad case name or --out: one line, before any flight.
    for bad, words in (
        (["faults", "--case", "bogus"], "unknown fault case 'bogus'"),
        (["faults", "--out", str(out / "faults.md")], "not a folder"),
    ):
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            rc = main([*bad, "--cache", str(tmp_path / "cache")])
        assert rc == 2 and stdout.getvalue() == ""
        lines = stderr.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rdip: error: ") and words in lines[0]


@pytest.mark.slow
def test_the_docs_fault_table_is_what_rdip_faults_prints(tmp_path, solve_cache):
    """docs/reference/reliability.md's fault-injection table is the output of `rdip faults`
    today (every case on transition 11, seed 1)."""
    from pathlib import Path

    out = tmp_path / "faults"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["faults", "--out", str(out), "--cache", str(solve_cache)])
    assert rc == 0
    want = [line for line in (out / "faults.md").read_text().splitlines() if line.startswith("|")]
    docs = Path(__file__).resolve().parents[1] / "docs" / "reference" / "reliability.md"
    text = docs.read_text()
    section = text[text.index("## Fault injection") : text.index("Reading it:")]
    have = [line for line in section.splitlines() if line.startswith("|")]
    assert len(have) == len(want)
    for doc_line, line in zip(have, want, strict=True):
        doc, now = _cells(doc_line), _cells(line)
        if not _blind_hold(now):
            assert doc_line == line
            continue
        # A frozen encoder in the upright hold: the arm creeps unseen until the reckoned motion
        # crosses the rule's threshold, so when that happens depends on the last bits of the
        # arithmetic (the BLAS kernels: docs/reference/reliability.md). Same fault, place,
        # kind of reason, brake and verdict; within the limit and the stop bound.
        assert [doc[i] for i in (0, 1, 6, 7)] == [now[i] for i in (0, 1, 6, 7)]
        assert _shape(doc[3]) == _shape(now[3])
        peak, limit = (float(v) for v in now[4].split(" of "))
        assert peak < limit and float(now[5]) <= FC.STOP_BOUND_S


def _cells(line: str) -> list[str]:
    """A Markdown table row's cells (an escaped \\| stays inside its cell)."""
    return [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]


def _blind_hold(cells: list[str]) -> bool:
    return cells[0].endswith("encoder frozen") and "(hold " in cells[1]


def _shape(reason: str) -> str:
    """A reason with its numbers taken out."""
    return re.sub(r"[-+]?\d+(\.\d+)?", "#", reason)
