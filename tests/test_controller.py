"""The 1 kHz controller (rdip.feedback.controller) on the simulated rig (rdip.rig.simulated): holding every EP,
TVLQR tracking against the bare feedforward, angle wrapping after the 2 pi transition, the safety
stop, determinism, and the step against the estimator and law written out from the tables."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rdip.core.equilibria import wrap_angle
from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.experiment.flight.loop import (
    FAULT_MODES,
    MODES,
    ExperimentLog,
    run_experiment,
    transition_metrics,
)
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Schedule, build_schedule
from rdip.feedback.supervisor import (
    BRAKE_TAU,
    REST_RATE,
    REST_SAMPLES,
    brake_distance,
    brake_time,
)
from rdip.feedforward.catalogue import Catalogue, load_catalogue
from rdip.feedforward.pipeline import SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.rig.plant import PROFILES, get_profile, perturbed_params
from rdip.rig.simulated import SimulatedRig

PARAMS = Params()
CAT = load_catalogue()
DT = 1e-3
HOLD, TRANSITION, FAULT, BRAKE, STOPPED = (
    MODES.index(m) for m in ("hold", "transition", "fault", "brake", "stopped")
)
# A transition starting at each EP: its schedule's first phase holds that EP.
STARTING_AT = {0: 1, 1: 2, 2: 3, 3: 4}


# ---- helpers ----------------------------------------------------------------------------------


def placeholder(tr) -> Trajectory:
    """A trajectory from the transition's start to its end, a straight line in the state (no
    solve, not dynamically feasible): enough to build a schedule whose first (hold) phase is all
    that is simulated (the schedule refuses a trajectory not ending at the transition's end)."""
    t = np.linspace(0.0, tr.T, 11)
    x = tr.x0 + (t / tr.T)[:, None] * (tr.xT - tr.x0)
    return Trajectory.from_knots("hermite-simpson", t, x, np.zeros(11), PARAMS, u_mid=np.zeros(10))


def one_transition_schedule(tr, traj, profile, first_start, cycle=5.0) -> Schedule:
    return build_schedule(
        Catalogue("one", (tr,), "test"),
        {tr.number: traj},
        PARAMS,
        quantised=profile.quantise,
        noise_std=profile.noise_std,
        first_start=first_start,
        cycle=cycle,
    )


def truncated(schedule: Schedule, n_steps: int) -> Schedule:
    """The first n_steps of a schedule (run_experiment runs every step of it)."""
    return dataclasses.replace(schedule, n_steps=n_steps, _index=schedule._index[:n_steps])


def fly(schedule, profile, x0, seed=0, **controller_kw) -> tuple[ExperimentLog, Params]:
    rng = np.random.default_rng(seed)
    plant_params = perturbed_params(PARAMS, profile.mismatch, rng)
    plant = SimulatedRig(plant_params, profile, x0, rng)
    ctl = TransitionController(schedule, delay_steps=profile.delay_steps, **controller_kw)
    return run_experiment(schedule, plant, ctl, profile), plant_params


def hold_schedule(ep_index, profile, seconds):
    tr = CAT.get(STARTING_AT[ep_index])
    assert tr.start.index == ep_index
    s = one_transition_schedule(tr, placeholder(tr), profile, first_start=seconds)
    n = round(seconds / DT)
    assert s.phases[0].kind == "hold" and s.phases[0].n == n
    return tr, truncated(s, n)


def first_fault(log) -> int | None:
    k = np.flatnonzero(np.isin(log.mode, FAULT_MODES))
    return int(k[0]) if k.size else None


# ---- trajectories (solved once) ---------------------------------------------------------------


@pytest.fixture(scope="module")
def trajectories():
    settings = SolverSettings(starts=1, search="full")
    return {
        k: solve_transition(TransitionProblem(CAT.get(k), PARAMS), settings).trajectory
        for k in (3, 11)
    }


# ---- holding the equilibria -------------------------------------------------------------------


@pytest.mark.parametrize("profile", ["ideal", "rig"])
@pytest.mark.parametrize("ep_index", [0, 1, 2, 3], ids=lambda i: f"EP{i}")
def test_hold_recovers_every_equilibrium_from_an_offset(ep_index, profile):
    prof = PROFILES[profile]
    tr, s = hold_schedule(ep_index, prof, seconds=8.0)
    x0 = tr.x0.copy()
    x0[1] += 0.05
    x0[2] += 0.05
    log, _ = fly(s, prof, x0, seed=3)
    assert log.fault_reason is None
    assert np.all(log.mode == HOLD)
    np.testing.assert_array_equal(log.x_ref, np.tile(tr.x0, (s.n_steps, 1)))
    err = wrap_angle(log.x_true[:, :3] - tr.x0[:3])
    after = log.t >= 4.0
    # Pendulums: within 0.01 rad from t = 4 s on (measured worst 0.005, EP1 rig).
    assert np.abs(err[after, 1:3]).max() < 0.01
    # The arm is pulled back (integral action) more slowly: within 0.03 rad over the last
    # half second (measured worst 0.012, EP3 rig), from excursions of up to 1.4 rad (EP3).
    last = log.t >= 7.5
    assert np.abs(err[last, 0]).max() < 0.03
    # The offset really had to be fought: it is 0.05 rad at the start.
    assert np.abs(err[0, 1:3]).min() == pytest.approx(0.05, abs=1e-12)
    # Rates settle too (the rig's quantisation leaves a small limit cycle: measured 0.12 rad/s).
    assert np.abs(log.x_true[last, 3:6]).max() < (0.05 if profile == "ideal" else 0.3)
    u_end = np.abs(log.u[last]).max()
    if profile == "ideal":
        assert u_end < 0.05  # measured < 2e-3
    else:
        assert u_end < 0.5 * s.phases[0].u_max  # quantisation chatter; measured < 19 rad/s^2
    # The estimate follows the truth (ideal: exact angles; rig: quantised, filtered).
    est_err = np.abs(log.x_est[after, :6] - log.x_true[after, :6]).max(axis=0)
    assert est_err[:3].max() < 0.005
    assert est_err[3:].max() < 0.2


@pytest.mark.parametrize("turns", [(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 2, -1)])
def test_hold_upright_with_the_pendulums_whole_turns_away_does_not_turn_back(turns):
    """EP3's reference has alpha = beta = 0; a plant at alpha = +-2 pi (or beta) is the same
    posture: the wrapped law holds it there instead of unwinding a full turn."""
    prof = PROFILES["ideal"]
    tr, s = hold_schedule(3, prof, seconds=4.0)
    x0 = tr.x0 + np.append(2 * np.pi * np.array(turns, float), np.zeros(4))
    x0[1] += 0.02
    log, _ = fly(s, prof, x0)
    assert log.fault_reason is None
    target = x0[1:3] - np.array([0.02, 0.0])
    assert np.abs(log.x_true[:, 1:3] - target).max() < 0.2  # never leaves the turn it is in
    assert np.abs(log.x_true[-500:, 1:3] - target).max() < 0.01
    assert np.abs(log.u[-500:]).max() < 0.5


# ---- tracking versus the bare feedforward -----------------------------------------------------


def open_loop(traj, profile, x0, seed):
    """u*(t_k) held over each sample (with the profile's delay), no feedback."""
    rng = np.random.default_rng(seed)
    plant = SimulatedRig(perturbed_params(PARAMS, profile.mismatch, rng), profile, x0, rng)
    M = round(traj.T / DT)
    u_ff = traj.input(np.arange(M) * DT)
    pending = 0.0
    for k in range(M):
        u = u_ff[k]
        if profile.delay_steps:
            u, pending = pending, u
        plant.step(u)
    return plant.state


@pytest.mark.parametrize(
    ("profile", "offset", "seed"),
    [("ideal", (0.03, 0.03), 0), ("ideal", (-0.03, 0.03), 0), ("rig", (0.03, -0.03), 2)],
)
def test_tvlqr_tracks_the_swing_up_where_the_feedforward_alone_fails(
    trajectories, profile, offset, seed
):
    prof = PROFILES[profile]
    tr, traj = CAT.get(11), trajectories[11]
    s = one_transition_schedule(tr, traj, prof, first_start=0.0, cycle=4.5)
    assert s.phases[1].kind == "transition" and s.phases[1].start == 0
    x0 = tr.x0.copy()
    x0[1:3] += offset
    log, _ = fly(s, prof, x0, seed=seed)
    M = round(traj.T / DT)
    assert log.fault_reason is None
    assert np.all(log.mode[:M] == TRANSITION) and np.all(log.mode[M:] == HOLD)
    assert np.all(log.transition[:M] == 11)
    err_T = np.abs(wrap_angle(log.x_true[M, 1:3] - tr.xT[1:3]))
    assert err_T.max() < 0.02  # measured <= 0.006
    m = transition_metrics(log, s, cycle=4.5)
    assert len(m) == 1 and m[0]["number"] == 11 and m[0]["success"]
    assert m[0]["last_second_max_error_rad"] < 0.01
    assert m[0]["peak_abs_theta_rad"] <= tr.limits.theta_max + 0.1
    # Along the way the tracking error never grows beyond its initial size much.
    assert max(m[0]["max_abs_alpha_error_rad"], m[0]["max_abs_beta_error_rad"]) < 0.1
    # The same start without feedback ends far from the upright target.
    x_ol = open_loop(traj, prof, x0, seed)
    err_ol = np.abs(wrap_angle(x_ol[1:3] - tr.xT[1:3]))
    assert err_ol.max() > 0.3  # measured 0.36 .. 2.1 rad


# ---- angle wrapping after transition 3 (alpha ends at +2 pi) ----------------------------------


@pytest.fixture(scope="module")
def after_transition_3(trajectories):
    prof = PROFILES["rig"]
    tr, traj = CAT.get(3), trajectories[3]
    assert tr.xT[1] == pytest.approx(2 * np.pi)
    s = one_transition_schedule(tr, traj, prof, first_start=0.5, cycle=5.0)
    log, _ = fly(s, prof, tr.x0, seed=1)
    return tr, s, log


def test_hold_after_transition_3_stays_at_alpha_two_pi(after_transition_3):
    _, s, log = after_transition_3
    hold = s.phases[2]
    assert hold.kind == "hold" and hold.equilibrium.index == 3
    assert hold.x_ref[0, 1] == pytest.approx(2 * np.pi)
    assert log.fault_reason is None
    k = slice(hold.start, hold.start + hold.n)
    alpha, beta = log.x_true[k, 1], log.x_true[k, 2]
    assert np.abs(alpha - 2 * np.pi).max() < 0.3  # no spurious turn back to 0 (measured 0.018)
    assert np.abs(beta).max() < 0.3
    assert np.abs(alpha[-500:] - 2 * np.pi).max() < 0.01
    assert np.abs(log.u[k]).max() <= hold.u_max
    # The command settles (the rig's quantisation leaves some chatter).
    assert np.abs(log.u[k][-500:]).mean() < 5.0
    m = transition_metrics(log, s)
    assert m[0]["success"]


def test_controller_output_is_invariant_to_whole_turns_of_the_measured_pendulums(
    after_transition_3,
):
    """Replay the measured angles of the run with +-2 pi added to alpha and beta: the wrapped
    law gives the same commands (up to rounding) through transition 3 and the hold after it."""
    _, s, log = after_transition_3
    ctl_a = TransitionController(s, delay_steps=1)
    ctl_b = TransitionController(s, delay_steps=1)
    shift = np.array([0.0, -2 * np.pi, 2 * np.pi])
    u_a = np.array([ctl_a.step(k, y) for k, y in enumerate(log.y)])
    u_b = np.array([ctl_b.step(k, y + shift) for k, y in enumerate(log.y)])
    np.testing.assert_array_equal(u_a, log.u)  # replay reproduces the run
    np.testing.assert_allclose(u_b, u_a, rtol=0, atol=1e-6)
    assert ctl_b.mode != "fault"


# ---- the safety stop --------------------------------------------------------------------------

MARGIN, NEIGHBOURHOOD = 0.3, 1.0  # passed explicitly: the rules, not the defaults, are tested
SAFETY = {"theta_margin": MARGIN, "neighbourhood": NEIGHBOURHOOD}


def assert_safe_stop_from(log, k_fault, u_max, rest_within_s):
    """The supervisor faulted at k_fault and not before; it braked with |u| <= u_max
    (mode 'brake'), then disabled the drive (mode 'stopped', u = 0 from then on) within
    `rest_within_s` of the fault; the run's fault record says so."""
    assert first_fault(log) == k_fault
    assert not np.any(np.isin(log.mode[:k_fault], FAULT_MODES))
    after = log.mode[k_fault:]
    assert after[0] == FAULT and not np.any(after[1:] == FAULT)
    stopped = np.flatnonzero(after == STOPPED)
    assert stopped.size, "the arm was never found at rest"
    k_rest = k_fault + int(stopped[0])
    assert np.all(log.mode[k_fault + 1 : k_rest] == BRAKE)
    assert np.all(log.mode[k_rest:] == STOPPED)  # stopped stays stopped
    assert (k_rest - k_fault) * DT <= rest_within_s
    assert np.abs(log.u[k_fault:]).max() <= u_max
    np.testing.assert_array_equal(log.u[k_rest:], 0.0)
    f = log.fault
    assert f["time_s"] == pytest.approx(k_fault * DT)
    assert f["at_rest_s"] == pytest.approx(k_rest * DT)
    assert f["reason"] == log.fault_reason
    assert f["peak_abs_theta_after_fault_rad"] == np.abs(log.x_true[k_fault:, 0]).max()
    return k_rest


@pytest.mark.parametrize("profile", ["ideal", "rig"])
def test_theta_beyond_its_limit_plus_margin_stops_the_controller(profile):
    prof = PROFILES[profile]
    tr, s = hold_schedule(0, prof, seconds=1.0)
    lim = s.phases[0].theta_max + MARGIN
    x0 = tr.x0.copy()
    x0[0] = lim + 0.05
    log, _ = fly(s, prof, x0, **SAFETY)
    # The arm is at rest: nothing to brake, the drive is off after REST_SAMPLES.
    k_rest = assert_safe_stop_from(log, 0, s.phases[0].u_max, rest_within_s=0.05)
    assert k_rest == REST_SAMPLES - 1
    assert np.abs(log.x_true[:, 3]).max() < 1e-9
    assert "theta" in log.fault_reason and "hold EP0" in log.fault_reason
    assert f"margin {MARGIN:g} rad" in log.fault_reason
    # ... but inside limit + margin it is not a fault (the margin is honoured).
    x0[0] = lim - 0.05
    log, _ = fly(s, prof, x0, **SAFETY)
    assert log.fault_reason is None
    assert np.abs(log.x_true[:, 0]).max() < lim


def test_a_fast_arm_faults_when_it_could_no_longer_be_braked_within_the_limit():
    """An arm-rate disturbance (13 rad/s against |u| <= 50 rad/s^2, which the hold does not
    brake at full force): the supervisor faults at the first sample where braking at u_max
    could no longer stop the arm within the limit + margin, while |theta| is still well inside,
    and the brake stops it where and when its law says (ideal rig: theta_ddot = u exactly):
    within the limit + margin."""
    prof = PROFILES["ideal"]
    tr, s = hold_schedule(0, prof, seconds=1.0)  # EP0 hold: the pendulums hang, stay near
    ph = s.phases[0]
    lim = ph.theta_max + MARGIN
    x0 = tr.x0.copy()
    x0[3] = 13.0
    assert brake_distance(13.0, ph.u_max, BRAKE_TAU) < lim  # stoppable at the start
    log, _ = fly(s, prof, x0, **SAFETY)
    k_fault = first_fault(log)
    assert k_fault is not None and k_fault > 10
    assert "could not be braked" in log.fault_reason
    # The rule, replayed with the true state and the acceleration applied meanwhile (no delay:
    # the previous command): the predicted stop crosses lim at k_fault.
    accel = np.concatenate(([0.0], log.u[:-1]))
    stops = log.y[:, 0] + [
        brake_distance(w, ph.u_max, BRAKE_TAU, accel=a)
        for w, a in zip(log.x_true[:, 3], accel, strict=True)
    ]
    assert np.abs(stops[: k_fault - 1]).max() <= lim < abs(stops[k_fault])
    assert abs(log.y[k_fault, 0]) < lim - 0.3  # far inside when it faults
    pend = np.abs(wrap_angle(log.y[:k_fault, 1:3] - tr.x0[1:3])).max()
    assert pend < NEIGHBOURHOOD  # the other rule did not fire first
    w_f, th_f = log.x_true[k_fault, 3], log.x_true[k_fault, 0]
    t_stop = brake_time(w_f, ph.u_max, BRAKE_TAU, REST_RATE)
    k_rest = assert_safe_stop_from(log, k_fault, ph.u_max, t_stop + (REST_SAMPLES + 2) * DT)
    assert (k_rest - k_fault) * DT >= t_stop - 2 * DT  # it did not give up early
    # No delay: the first brake command applies at the fault; it stops where the law says.
    travel = brake_distance(w_f, ph.u_max, BRAKE_TAU, latency=0.0)
    assert log.x_true[k_rest, 0] == pytest.approx(th_f + travel, abs=0.005)
    assert np.abs(log.x_true[:, 0]).max() <= lim
    assert abs(log.x_true[k_rest, 3]) < REST_RATE
    # After the stop u = 0: the rate it was stopped at stays (theta_ddot = u = 0).
    np.testing.assert_allclose(log.x_true[k_rest + 1 :, 3], log.x_true[k_rest + 1, 3], atol=1e-12)


@pytest.mark.parametrize(("index", "name"), [(1, "pendulum 1 (alpha)"), (2, "pendulum 2 (beta)")])
def test_a_pendulum_far_from_its_reference_stops_the_controller(index, name):
    prof = PROFILES["ideal"]
    tr, s = hold_schedule(3, prof, seconds=1.0)
    x0 = tr.x0.copy()
    x0[index] += NEIGHBOURHOOD + 0.05
    log, _ = fly(s, prof, x0, **SAFETY)
    assert_safe_stop_from(log, 0, s.phases[0].u_max, rest_within_s=0.05)
    assert name in log.fault_reason and "from its reference" in log.fault_reason


@pytest.mark.parametrize("profile", ["ideal", "rig"])
def test_a_pendulum_knocked_over_stops_the_controller_when_it_leaves_the_neighbourhood(profile):
    """Upright hold hit by a huge disturbance (alpha_dot = 12 rad/s): the top link falls; the
    fault comes at the first sample where a wrapped pendulum error exceeds 1 rad; the arm,
    turning then, is braked to rest within 1 s."""
    prof = PROFILES[profile]
    tr, s = hold_schedule(3, prof, seconds=2.0)
    x0 = tr.x0.copy()
    x0[4] = 12.0
    log, _ = fly(s, prof, x0, seed=1, **SAFETY)
    lim = s.phases[0].theta_max + MARGIN
    far = np.abs(wrap_angle(log.y[:, 1:3] - tr.x0[1:3])).max(axis=1) > NEIGHBOURHOOD
    assert far.any()
    k_fault = int(np.flatnonzero(far)[0])
    assert k_fault > 10
    assert np.abs(log.y[: k_fault + 1, 0]).max() <= lim  # the theta rule did not fire
    assert abs(log.x_true[k_fault, 3]) > 1.0  # there was something to brake
    k_rest = assert_safe_stop_from(log, k_fault, s.phases[0].u_max, rest_within_s=1.0)
    assert "pendulum" in log.fault_reason
    assert np.abs(log.x_true[:, 0]).max() <= lim  # braked within the limit + margin
    assert np.abs(log.x_true[k_rest:, 3]).max() < 2 * REST_RATE  # at rest (lag: rig)
    # The stop stays: the pendulums swing on freely, far from upright, u = 0.
    assert np.abs(wrap_angle(log.x_true[-1, 1:3])).max() > 1.0


def test_a_faulted_controller_brakes_then_stays_stopped_until_reset():
    tr, s = hold_schedule(0, PROFILES["ideal"], seconds=1.0)
    ctl = TransitionController(s, delay_steps=1)
    y_bad = tr.x0[:3] + np.array([5.0, 0.0, 0.0])
    assert ctl.step(0, y_bad) == 0.0 and ctl.mode == "fault" and ctl.drive_enabled
    reason = ctl.fault_reason
    # The arm reads still: nothing to brake; at rest after REST_SAMPLES, the drive goes off.
    y_good = tr.x0[:3] + np.array([0.0, 0.05, 0.0])
    u = [ctl.step(k, y_good) for k in range(1, 50)]
    assert u == [0.0] * 49
    assert ctl.mode == "stopped" and not ctl.drive_enabled and ctl.fault_reason == reason
    assert ctl.fault.at_rest == REST_SAMPLES - 1 and ctl.fault.step == 0
    ctl.reset()
    assert ctl.mode == "hold" and ctl.fault_reason is None and ctl.fault is None
    assert ctl.drive_enabled
    assert ctl.step(0, y_good) != 0.0  # back in business: it reacts to the offset


def test_controller_rejects_an_unsupported_delay():
    _, s = hold_schedule(0, PROFILES["ideal"], seconds=0.1)
    with pytest.raises(ValueError, match="delay_steps"):
        TransitionController(s, delay_steps=2)


# ---- determinism ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_swing_up(trajectories):
    prof = PROFILES["rig"]
    tr = CAT.get(11)
    s = one_transition_schedule(tr, trajectories[11], prof, first_start=0.3, cycle=5.0)
    return truncated(s, 2000), tr, prof


def test_same_seed_gives_bit_identical_logs(short_swing_up):
    s, tr, prof = short_swing_up
    x0 = tr.x0 + np.array([0, 0.02, -0.02, 0, 0, 0, 0])
    (a, pa), (b, pb) = fly(s, prof, x0, seed=7), fly(s, prof, x0, seed=7)
    assert pa == pb
    for f in dataclasses.fields(ExperimentLog):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and va.tobytes() == vb.tobytes(), f.name
        else:
            assert va == vb, f.name
    assert np.any(a.mode == TRANSITION)  # the run covered part of the transition


def test_different_seed_gives_a_different_plant(short_swing_up):
    s, tr, prof = short_swing_up
    (a, pa), (b, pb) = fly(s, prof, tr.x0, seed=7), fly(s, prof, tr.x0, seed=8)
    assert pa != pb
    da, db, nominal = pa.as_dict(), pb.as_dict(), PARAMS.as_dict()
    changed = [n for n in nominal if da[n] != db[n]]
    drawn = [n for n, v in nominal.items() if n != "g" and v != 0]  # a zero friction stays 0
    assert set(changed) == set(drawn)
    assert da["g"] == db["g"] == nominal["g"]
    for n in changed:  # within the profile's +-3 %
        assert abs(da[n] / nominal[n] - 1) <= prof.mismatch + 1e-12
    assert not np.array_equal(a.x_true, b.x_true)
    # perturbed_params itself: seeded, and zero mismatch is the identity.
    assert perturbed_params(PARAMS, 0.03, np.random.default_rng(7)) == pa
    assert perturbed_params(PARAMS, 0.0, np.random.default_rng(7)) == PARAMS


def test_unknown_profile_is_rejected():
    assert get_profile("rig") is PROFILES["rig"]
    with pytest.raises(RdipError, match="unknown profile 'bench'"):
        get_profile("bench")


# ---- the step against the documented estimator and law ------------------------------------


def _phase_of(schedule: Schedule, k: int):
    """(phase, local step) of step k, found from the phases' own [start, start + n) ranges."""
    k = min(max(k, 0), schedule.n_steps - 1)
    (ph,) = [p for p in schedule.phases if p.start <= k < p.start + p.n]
    return ph, k - ph.start


def _tables(ph, j):
    """x*_j, u*_j, K_j, A_d,j, B_d,j, L_j of a phase (constant tables have one row)."""
    i = min(j, ph.x_ref.shape[0] - 1)
    g = j if ph.K.shape[0] > 1 else 0
    return ph.x_ref[i], float(ph.u_ref[i]), ph.K[g], ph.Ad[g], ph.Bd[g], ph.L[g]


def reference_commands(schedule: Schedule, ys: np.ndarray, delay_steps: int):
    """The controller written out from docs/reference/feedback.md with the schedule's tables: a Kalman
    filter on the error e = x - x* (angles wrapped), the integral of theta restarted at every
    phase, u = sat(u* - K e_hat); with a one-sample delay the command computed at k applies over
    [k+1, k+2), so e_hat is first predicted one step with (A_d, B_d) and the previous command.
    Returns the commands (K,) and the estimated states x* + e_hat (K, 7)."""
    u_out, x_est = np.empty(len(ys)), np.empty((len(ys), 7))
    e_pred = np.zeros(7)  # predicted error (6 estimated states; [6] the theta integral)
    u_prev, ph_prev = 0.0, None
    for k, y in enumerate(ys):
        ph, j = _phase_of(schedule, k)
        x_ref, u_ref, K, Ad, Bd, L = _tables(ph, j)
        if ph is not ph_prev:
            e_pred[6] = 0.0
        meas = np.array([y[0] - x_ref[0], *wrap_angle(y[1:3] - x_ref[1:3])])
        e_hat = e_pred.copy()
        e_hat[:6] += L @ (meas - e_pred[:3])
        x_est[k] = x_ref + e_hat
        if delay_steps == 0:
            u = float(np.clip(u_ref - K @ e_hat, -ph.u_max, ph.u_max))
            e_pred = Ad @ e_hat + Bd * (u - u_ref)
        else:
            e_next = Ad @ e_hat + Bd * (u_prev - u_ref)
            ph_n, j_n = _phase_of(schedule, k + 1)
            if ph_n is not ph:
                e_next[6] = 0.0
            _, un_ref, Kn, *_ = _tables(ph_n, j_n)
            u = float(np.clip(un_ref - Kn @ e_next, -ph_n.u_max, ph_n.u_max))
            e_pred, u_prev = e_next, u
        u_out[k] = u
        ph_prev = ph
    return u_out, x_est


@pytest.mark.parametrize("delay_steps", [0, 1])
def test_controller_step_is_the_documented_estimator_and_law(short_swing_up, delay_steps):
    """Replay measured angles of a hold -> swing-up run (with a jolt that saturates u) through
    the controller and through the estimator and law written out from the tables: the
    commands and estimates agree to rounding, over the hold, the hand-over and the transition."""
    s, tr, prof = short_swing_up
    x0 = tr.x0 + np.array([0.0, 0.03, -0.03, 0.0, 0.0, 0.0, 0.0])
    log, _ = fly(s, prof, x0, seed=7)
    ys = log.y.copy()
    ys[150:170, 1] += 0.1  # a 20 ms, 0.1 rad jolt of pendulum 1: drives u to its limit
    # The jolt is an encoder glitch (130 counts in one sample), which the supervisor rightly
    # faults on (tests/test_safe_stop.py); the law is what is tested here: no encoder checks.
    ctl = TransitionController(s, delay_steps=delay_steps, encoder_gate=None)
    u, x_est = np.empty(s.n_steps), np.empty((s.n_steps, 7))
    for k, y in enumerate(ys):
        u[k] = ctl.step(k, y)
        x_est[k] = ctl.x_est
    u_ref, x_est_ref = reference_commands(s, ys, delay_steps)
    assert ctl.mode == "transition" and ctl.fault_reason is None
    np.testing.assert_allclose(u, u_ref, rtol=1e-9, atol=1e-9 * np.abs(u_ref).max())
    np.testing.assert_allclose(x_est, x_est_ref, rtol=0, atol=1e-12)
    # The replay exercised what it claims to: the saturation, both phases, the hand-over.
    assert np.sum(np.abs(u_ref[:300]) == s.phases[0].u_max) >= 5  # measured 14
    k_tr = s.phases[1].start
    assert 0 < k_tr < s.n_steps - 1000
    assert np.abs(u_ref[k_tr:]).max() > 10.0  # the swing-up's feedforward is in the command
    # The law is u = u* - K (x_hat - x*): with no delay, recomputed from the logged estimate.
    if delay_steps == 0:
        law = np.empty(s.n_steps)
        for k in range(s.n_steps):
            ph, j = _phase_of(s, k)
            x_ref, u_star, K, *_ = _tables(ph, j)
            law[k] = np.clip(u_star - K @ (x_est[k] - x_ref), -ph.u_max, ph.u_max)
        np.testing.assert_allclose(u, law, rtol=1e-9, atol=1e-9 * np.abs(u_ref).max())
