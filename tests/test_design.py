"""Design files: the round trip, refusals by name, what a design does to the schedule, the
margins in the feedforward, and the linearised closed-loop sensitivity the tube rule uses."""

from __future__ import annotations

import re
import tomllib
from dataclasses import replace
from importlib import resources

import numpy as np
import pytest

from rdip.core.equilibria import equilibria
from rdip.core.params import Params
from rdip.design import DEFAULT_DESIGN, Design, DesignError, design_names, load_design, with_sets
from rdip.design.apply import TubeRule, holds_for, tightened, with_margins
from rdip.design.schema import FIELDS, Q_MAX, R_MAX, R_MIN, fields_table
from rdip.feedback.estimator import W_RATES
from rdip.feedback.hold import Q_HOLD, R_HOLD, hold_gains
from rdip.feedback.schedule import ScheduleOptions, build_schedule
from rdip.feedback.sensitivity import closed_loop_sensitivity, state_sigma
from rdip.feedback.tracking import Q_TRACK, R_TRACK, discrete_tracking
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from support import record_estimates

CAT = load_catalogue()
PARAMS = Params()
FAST = SolverSettings(starts=1, search="full")


# ---- the file -----------------------------------------------------------------------------------


def test_the_paper_design_is_the_code_s_paper_choices():
    d = load_design("paper")
    np.testing.assert_array_equal(d.hold.Q, Q_HOLD)
    np.testing.assert_array_equal(d.hold.R, R_HOLD)
    np.testing.assert_array_equal(d.tracking.Q, Q_TRACK)
    np.testing.assert_array_equal(d.tracking.R, R_TRACK)
    np.testing.assert_array_equal(d.estimator.rate_noise, W_RATES)
    assert d.tracking.terminal_scale == 1.0 and d.controller.command_limit == 1.0
    assert not d.feedforward.has_margins and d.feedforward.candidate == "energy"


@pytest.mark.parametrize("name", ["paper", "tube"])
def test_a_design_survives_its_file(name, tmp_path):
    d = load_design(name)
    path = tmp_path / "d.toml"
    d.to_toml(path, provenance={"note": "test"})
    back = load_design(path)
    assert back == d
    assert back.content_hash() == d.content_hash()
    assert tomllib.loads(path.read_text())["provenance"]["note"] == "test"


def test_the_hash_follows_the_choices_not_the_name():
    d = load_design("paper")
    assert d.renamed("other", "x").content_hash() == d.content_hash()
    w = replace(d.tracking, r=2.0)
    assert replace(d, tracking=w).content_hash() != d.content_hash()


@pytest.mark.parametrize(
    "edit, names",
    [
        ('format = "other"', "'format'"),
        ("version = 2", "'version'"),
        ("[hold]\nq = [1, 2, 3]", "[hold] q"),
        ("[tracking]\nr = -1.0", "[tracking] r"),
        ("[tracking]\nterminal_scale = 0", "terminal_scale"),
        ("[feedforward]\nu_margin = 0.9", "u_margin"),
        ('[feedforward]\ncandidate = "luck"', "candidate"),
        ("[feedforward]\nmax_price = -1", "max_price"),
        ("[feedforward]\nspare = 1", "'spare'"),
        ("[estimator]\nrate_noise = [0.1, 0.0, 0.1]", "rate_noise"),
        ("[controller]\ncommand_limit = 0.5", "command_limit"),
        ("[controller]\ndrive_lag = 1", "drive_lag"),
        ("[controller]\ndrive_limit = -120", "drive_limit"),
        ("[controller]\ndrive_limit = 0.5", "drive_limit"),
        ('[controller]\ndrive_limit = "120"', "drive_limit"),
        ("[controller]\nlatency_max = -0.01", "latency_max"),
        ("[controller]\nlatency_max = 0.0005", "latency_max"),
        ("[controller]\nlatency_max = 0.0125", "latency_max"),
        ("[controller]\nlatency_max = 0.03", "latency_max"),
        ('[controller]\nlatency_max = "0.02"', "latency_max"),
        ("[estimator]\nparameter_directions = -1", "parameter_directions"),
        ("[estimator]\nparameter_directions = 2.5", "parameter_directions"),
        ("[estimator]\nparameter_directions = 40", "parameter_directions"),
        ("[estimator]\nparameter_level = 0", "parameter_level"),
        ("[estimator]\nparameter_rate_noise = [0.1, 0.1]", "parameter_rate_noise"),
        ("[estimator]\nparameter_carry = 1", "parameter_carry"),
        ("[estimator]\nparameter_bound = -0.1", "parameter_bound"),
        ("[estimator]\nparameter_bound = 2", "parameter_bound"),
        ('[estimator]\nparameter_bound = "0.2"', "parameter_bound"),
        ("colour = 1", "'colour'"),
        ('[feedforward]\ntransitions = { "x" = { theta_margin = 0.1 } }', "'x'"),
        ('[feedforward]\ntransitions = { "0" = { theta_margin = 0.1 } }', "'0'"),
        ('[feedforward]\ntransitions = { "12" = { theta = 0.1 } }', "transitions.12"),
        ('[feedforward]\ntransitions = { "12" = { u_margin = 0.6 } }', "transitions.12.u_margin"),
        ('[feedforward]\ntransitions = { "12" = {} }', "transitions.12"),
        ("[feedforward]\ntransitions = 0.2", "transitions"),
        ("[hold]\nrobust_level = 0.5", "robust_level"),
        ("[hold]\nrobust_level = -0.1", "robust_level"),
        ('[hold]\nrobust_level = "0.1"', "robust_level"),
    ],
)
def test_a_bad_design_file_is_refused_naming_the_key(edit, names, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(f'format = "rdip-design"\nversion = 1\n{edit}\n')
    if edit.startswith("format") or edit.startswith("version"):
        path.write_text(
            edit
            + ("\nversion = 1\n" if edit.startswith("format") else '\nformat = "rdip-design"\n')
        )
    with pytest.raises(DesignError) as info:
        load_design(path)
    assert names in str(info.value) and str(path) in str(info.value)


# ---- the schema -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", design_names())
def test_a_shipped_design_file_is_what_its_design_writes(name):
    """Each shipped file is current: read, written again, the same text (comments included),
    and read back the same design with the same hash."""
    text = (resources.files("rdip") / "data" / "designs" / f"{name}.toml").read_text("utf-8")
    d = load_design(name)
    assert d.to_toml_text() == text
    assert Design.from_mapping(tomllib.loads(d.to_toml_text()), "again") == d


def test_the_default_design_round_trips_through_its_file(tmp_path):
    d = load_design()
    assert d.name == DEFAULT_DESIGN
    d.to_toml(tmp_path / "d.toml", {"note": "x"})
    back = load_design(tmp_path / "d.toml")
    assert back == d and back.content_hash() == d.content_hash()


def test_the_shipped_hashes_stay_what_they_were():
    """A field added later is left out of the canonical form while off, so the designs that
    do not use it keep their hash (the paper's and the tube's since before the schema)."""
    assert load_design("paper").content_hash() == "487a0bba6b7dbd40"
    assert load_design("tube").content_hash() == "7a00e64a66739c69"
    assert Design().content_hash() == load_design("paper").content_hash()


def _inside(f):
    """A value of field f inside its range, other than its default."""
    s = f.spec
    if s.kind == "flag":
        return not f.default
    if s.kind == "choice":
        return next(c for c in s.choices if c != f.default)
    if s.kind == "count":
        return s.hi
    if s.kind == "vector":
        return [s.hi] * s.length
    if s.kind == "margins":
        return {"3": {s.keys[0]: s.hi}}
    return s.step * round(s.hi / s.step) if s.step else s.hi


def _outside(f) -> list:
    """Values field f must refuse: beyond each end, of another type, not finite."""
    s = f.spec
    if s.kind == "choice":
        return ["luck", 1]
    if s.kind == "count":
        return [s.hi + 1, -1, 2.5, True]
    if s.kind == "vector":
        return [[s.hi * 10] * s.length, [s.lo - 1] * s.length, [1.0] * (s.length - 1), "x"]
    if s.kind == "margins":
        return [{"3": {s.keys[0]: s.hi * 2}}, {"x": {s.keys[0]: 0.1}}, 0.2]
    bad = [s.hi * 10 if s.hi else 1.0, float("nan"), float("inf"), "1"]
    if not (s.lo <= 0 <= s.hi) and s.off != 0:
        bad.append(0.0)
    if s.lo > 0:
        bad.append(-s.lo)
    if s.step:
        bad.append(s.step * 1.5)
    return bad


@pytest.mark.parametrize("f", FIELDS, ids=lambda f: f.key)
def test_every_field_round_trips_and_refuses_what_it_cannot_take(f, tmp_path):
    """A value inside the range survives the file and changes the hash; at its off value a
    field written only when set is absent from the canonical form; values beyond the range,
    of another type or not finite are refused in one line naming [section] key."""
    d = load_design("paper")
    if f.spec.requires:
        d = d.with_values({f"{f.section}.{f.spec.requires}": 1})
    v = _inside(f)
    changed = d.with_values({f.key: v})
    changed.to_toml(tmp_path / "d.toml")
    assert load_design(tmp_path / "d.toml") == changed
    assert changed.content_hash() != d.content_hash()
    if f.spec.written == "set":
        off = d.with_values({f.key: f.spec.off})
        assert f.name not in off.as_dict()[f.section]
    for bad in _outside(f):
        with pytest.raises(DesignError) as e:
            d.with_values({f.key: bad})
        assert f"[{f.section}] {f.name}" in str(e.value) and "\n" not in str(e.value)


def test_a_field_that_requires_another_does_not_count_without_it():
    d = load_design("paper")
    level = d.with_values({"estimator.parameter_level": 0.2})
    assert level.content_hash() == d.content_hash()  # no adaptive tracking: no level
    on = d.with_values({"estimator.parameter_directions": 4})
    assert on.with_values({"estimator.parameter_level": 0.2}).content_hash() != on.content_hash()


def test_retired_keys_are_read_at_their_off_value_only(tmp_path):
    """Design files and run folders written before parameter_carry and robust_level left the
    schema still load; a retired key set on is refused, naming it."""
    path = tmp_path / "old.toml"
    path.write_text(
        'format = "rdip-design"\nversion = 1\n[hold]\nrobust_level = 0.0\n'
        "[estimator]\nparameter_carry = false\n"
    )
    assert load_design(path) == Design(name="old")
    path.write_text('format = "rdip-design"\nversion = 1\n[estimator]\nparameter_carry = true\n')
    with pytest.raises(DesignError, match=r"\[estimator\] parameter_carry was retired"):
        load_design(path)


def test_set_changes_one_field_checked_as_the_file_is():
    d = with_sets(
        load_design("adaptive"), ["controller.latency_max=0", "feedforward.candidate=energy"]
    )
    assert d.controller.latency_max == 0.0 and d.feedforward.candidate == "energy"
    assert "latency_max" not in d.as_dict()["controller"]
    assert "--set" in d.description and d.name == "adaptive"
    assert d.content_hash() != load_design("adaptive").content_hash()
    for bad, words in (
        ("controller.latency=0", "unknown design field 'controller.latency'"),
        ("latency_max=0", "unknown design field 'latency_max'"),
        ("controller.latency_max", "expected SECTION.KEY=VALUE"),
        ("controller.latency_max=0.5", "[controller] latency_max must be"),
        ("hold.q=[1, 2]", "[hold] q must be a list of 7 numbers"),
        ("hold.r=1e-300", "[hold] r must be in [1e-06, 1e+06]"),
    ):
        with pytest.raises(DesignError, match=re.escape(words)):
            with_sets(load_design("adaptive"), [bad])


def test_the_fields_table_lists_every_field_once():
    rows = [r for r in fields_table().splitlines()[2:]]
    assert [r.split("`")[1] for r in rows] == [f.key for f in FIELDS]
    assert len({f.key for f in FIELDS}) == len(FIELDS)


@pytest.mark.parametrize(
    "q_scale, r", [(Q_MAX, R_MIN), (Q_MAX, R_MAX), (1e-6, R_MIN), (1e-6, R_MAX)]
)
def test_the_riccati_designs_solve_at_the_corners_of_the_weights_range(q_scale, r):
    """The schema's weight ranges are ones every LQ design of the package solves: the hold at
    every equilibrium and the tracking of the swing-up, every entry of Q at Q_MAX or at 1e-6
    (0 on the arm leaves no hold: the next test) and R at either end of its range: finite
    gains, stable holds."""
    q = np.full(7, q_scale)
    for ep in equilibria(2):
        h = hold_gains(ep, PARAMS, Q=np.diag(q), R=np.array([[r]]))
        assert np.all(np.isfinite(h.K_d)) and np.max(np.abs(h.poles_d)) < 1
    tr = CAT.get(11)  # the swing-up, along the straight line between its ends
    t = np.linspace(0.0, tr.T, 41)
    x = np.outer(1 - t / tr.T, tr.x0) + np.outer(t / tr.T, tr.xT)
    traj = Trajectory.from_knots("trapezoidal", t, x, np.zeros(t.size), PARAMS)
    hold = hold_gains(tr.end, PARAMS, Q=np.diag(q), R=np.array([[r]]))
    _, K, *_ = discrete_tracking(traj, PARAMS, hold.P_d, Q=np.diag(q), R=np.array([[r]]))
    assert np.all(np.isfinite(K))


def test_a_hold_that_does_not_hold_is_refused_naming_the_equilibrium_and_weights():
    """No weight on the arm (its position, rate, integral): the LQR leaves the arm's modes on
    the unit circle. The design says which hold, which weights, and what to try."""
    d = load_design("paper").with_values({"hold.q": [0.0, 300.0, 500.0, 0.0, 10.0, 40.0, 0.0]})
    with pytest.raises(DesignError, match=r"the hold at EP0 .* \[hold\] q = \[0.0, 300.0"):
        holds_for(d, PARAMS)


# ---- what a design does -------------------------------------------------------------------------


def test_margins_tighten_the_three_limits_and_nothing_else():
    ff = replace(
        load_design("paper").feedforward, theta_margin=0.2, theta_dot_margin=0.1, u_margin=0.3
    )
    tight = with_margins(CAT, ff)
    for a, b in zip(CAT, tight, strict=True):
        assert b.limits.theta_max == pytest.approx(0.8 * a.limits.theta_max)
        assert b.limits.theta_dot_max == pytest.approx(0.9 * a.limits.theta_dot_max)
        assert b.limits.u_max == pytest.approx(0.7 * a.limits.u_max)
        assert (b.T, b.start, b.end) == (a.T, a.start, a.end)
        np.testing.assert_array_equal(b.x0, a.x0)
    assert with_margins(CAT, load_design("paper").feedforward) is CAT


def test_a_transition_s_own_margins_replace_the_design_wide_ones_there_only(tmp_path):
    own = ((3, (("u_margin", 0.1),)), (12, (("theta_margin", 0.25), ("u_margin", 0.0))))
    ff = replace(load_design("paper").feedforward, u_margin=0.2, transitions=own)
    tight = with_margins(CAT, ff)
    for a, b in zip(CAT, tight, strict=True):
        m_theta = 0.25 if a.number == 12 else 0.0
        m_u = {3: 0.1, 12: 0.0}.get(a.number, 0.2)
        assert b.limits.theta_max == pytest.approx((1 - m_theta) * a.limits.theta_max)
        assert b.limits.theta_dot_max == a.limits.theta_dot_max
        assert b.limits.u_max == pytest.approx((1 - m_u) * a.limits.u_max)
    d = replace(load_design("adaptive"), feedforward=ff)
    path = tmp_path / "d.toml"
    d.to_toml(path)
    back = load_design(path)
    assert back == d and back.feedforward.margins(12) == (0.25, 0.0, 0.0)
    assert back.content_hash() != load_design("adaptive").content_hash()
    # Margins of one transition alone are margins: the price and the solve see them.
    alone = replace(load_design("paper").feedforward, transitions=((12, (("theta_margin", 0.1),)),))
    assert alone.has_margins
    assert with_margins(CAT, alone).get(11).limits == CAT.get(11).limits
    assert with_margins(CAT, alone).get(12).limits.theta_max == pytest.approx(0.9 * 1.5)


# The tests below share two solves of transition 8 (~1 min): marked slow.


@pytest.fixture(scope="module")
def transition_8():
    """The cheapest transition, solved at the catalogue's limits and inside a 30 % u margin."""
    tr = CAT.get(8)
    ff = replace(load_design("paper").feedforward, u_margin=0.3, theta_dot_margin=0.2)
    tight = solve_transition(
        TransitionProblem(tr.with_(limits=tightened(tr.limits, ff, tr.number)), PARAMS), FAST
    )
    # The catalogue's limits, from the margin's solution (feasible there too): a local solve can
    # only descend from it, so the difference is the energy the margin costs at this optimum.
    from_tight = replace(FAST, explore=(), starts=0)
    plain = solve_transition(
        TransitionProblem(tr, PARAMS), from_tight, guesses=(("margin solution", tight.trajectory),)
    )
    return tr, ff, plain, tight


@pytest.mark.slow
def test_a_solution_inside_margins_respects_them_and_costs_energy(transition_8):
    tr, ff, plain, tight = transition_8
    t = np.linspace(0.0, tr.T, 4001)
    x, u = tight.trajectory.state(t), tight.trajectory.input(t)
    assert np.abs(u).max() <= tr.limits.u_max * (1 - ff.u_margin) * (1 + 1e-6)
    assert np.abs(x[:, 3]).max() <= tr.limits.theta_dot_max * (1 - ff.theta_dot_margin) * (1 + 1e-6)
    assert tight.verification.passed
    # Without the margin the same motion uses more u than the margin leaves (else the test
    # proves nothing), and it is cheaper: the margin has a price.
    assert np.abs(plain.trajectory.input(t)).max() > tr.limits.u_max * (1 - ff.u_margin)
    assert tight.energy >= plain.energy * (1 - 1e-6)


@pytest.mark.slow
def test_the_paper_design_builds_the_paper_schedule(transition_8):
    tr, _, plain, _ = transition_8
    from rdip.feedforward.catalogue import Catalogue

    one = Catalogue("one", (tr,), "test")
    trajs = {8: plain.trajectory}
    a = build_schedule(one, trajs, PARAMS)
    d = load_design("paper")
    b = build_schedule(
        one,
        trajs,
        PARAMS,
        holds=holds_for(d, PARAMS),
        options=ScheduleOptions(rate_noise=d.estimator.rate_noise),
    )
    for pa, pb in zip(a.phases, b.phases, strict=True):
        for f in ("K", "Ad", "Bd", "L", "x_ref", "u_ref"):
            np.testing.assert_array_equal(getattr(pa, f), getattr(pb, f))
    c = build_schedule(one, trajs, PARAMS, options=ScheduleOptions(command_limit=1.5))
    assert [p.u_max for p in c.phases] == [1.5 * p.u_max for p in a.phases]
    # Past the drive's limit the supervisor would count on braking the drive cannot deliver.
    capped = build_schedule(
        one, trajs, PARAMS, options=ScheduleOptions(command_limit=10.0, drive_limit=120.0)
    )
    assert tr.limits.u_max < 120.0 < 10 * tr.limits.u_max
    assert [p.u_max for p in capped.phases] == [120.0] * len(a.phases)


# ---- the tube ---------------------------------------------------------------------------------


def _fly_full_state(traj, params, K, x0, dt=1e-3):
    """The transition flown with exact full-state TVLQR on a plant of `params` (RK4, 4 substeps
    per sample, u held over each sample): the state at T."""
    from rdip.core.model import dynamics

    M = K.shape[0]
    t = np.arange(M + 1) * dt
    xr, ur = traj.state(t), traj.input(t)
    x = x0.copy()
    h = dt / 4
    for k in range(M):
        u = ur[k] - K[k] @ (x - xr[k])
        for _ in range(4):
            k1 = dynamics(x, u, params)
            k2 = dynamics(x + h / 2 * k1, u, params)
            k3 = dynamics(x + h / 2 * k2, u, params)
            k4 = dynamics(x + h * k3, u, params)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x, xr[-1]


@pytest.mark.slow
def test_the_sensitivity_predicts_the_closed_loop_s_response_to_a_parameter_error(transition_8):
    tr, _, plain, _ = transition_8
    traj = plain.trajectory
    hd = hold_gains(tr.end, PARAMS)
    _, K, Ad, Bd, _ = discrete_tracking(traj, PARAMS, hd.P_d)
    X = closed_loop_sensitivity(traj, PARAMS, K, Ad, Bd)
    x_nom, _ = _fly_full_state(traj, PARAMS, K, tr.x0)
    e = 2e-3
    for name in ("L1", "M2"):
        j = Params.index()[name]
        off = PARAMS.replace(**{name: getattr(PARAMS, name) * (1 + e)})
        x_off, _ = _fly_full_state(traj, off, K, tr.x0)
        got = (x_off - x_nom)[:6]
        want = X[-1, :6, j] * e
        # Linear in e: the second-order remainder and the ZOH of F are ~1 % here.
        assert np.abs(got - want).max() <= 0.05 * np.abs(want).max() + 1e-7, (name, got, want)
    assert np.all(X[:, :, Params.index()["g"]] == 0)
    assert state_sigma(X).shape == (X.shape[0], 7)


@pytest.mark.slow
def test_the_tube_rule_scores_a_trajectory_by_its_sensitivity(transition_8):
    tr, _, plain, _ = transition_8
    d = load_design("paper")
    rule = TubeRule(
        PARAMS, d.hold.q, d.hold.r, d.tracking.q, d.tracking.r, d.tracking.terminal_scale
    )
    s = rule.score(tr, plain.trajectory)
    assert s["measure"] == pytest.approx(s["theta"] + s["pendulums"])
    t = np.linspace(0, tr.T, 2001)
    assert s["theta"] > np.abs(plain.trajectory.state(t)[:, 0]).max() / tr.limits.theta_max
    assert rule.key()["rule"] == "tube"


def test_the_tube_rule_keeps_the_least_sensitive_solution_within_its_energy_cap():
    from types import SimpleNamespace as NS

    from rdip.feedforward.pipeline import keep_best

    class Rule:  # the measure of each stand-in trajectory is its label
        def __init__(self, cap):
            self.max_price = cap

        def score(self, _transition, trajectory):
            return {"measure": trajectory}

    def step(energy, measure):  # fixed T: the objective is the energy
        return NS(solution=NS(energy=energy, cost=energy), trajectory=measure, origin=f"J={energy}")

    verified = [step(100.0, 5.0), step(125.0, 3.0), step(180.0, 1.0)]
    problem = NS(transition=None)
    assert keep_best(problem, verified, None)[0] is verified[0]  # the energy rule: the cheapest
    # ... also when a rival refined after the first is cheaper (the coarse order is not the
    # refined one: rdip.feedforward.pipeline._rival)
    assert keep_best(problem, verified[::-1], None)[0] is verified[0]
    assert keep_best(problem, verified, Rule(1.0))[0] is verified[2]  # all within 2 x: the least
    assert keep_best(problem, verified, Rule(0.3))[0] is verified[1]  # 180 is beyond 1.3 x 100
    assert keep_best(problem, verified, Rule(0.0))[0] is verified[0]


@pytest.mark.slow
def test_adaptive_tracking_estimates_and_compensates_a_rig_that_is_off():
    """Transition 7 (both pendulums down from upright, where the tours at +-5 % lose the arm) on
    the rig profile with L1, M2 and l2 off by 5 % either way: the adaptive design's estimate
    points along the true error (in its own directions) and its law keeps theta much closer to
    the reference than the same design without adaptation; on the nominal rig it stays within
    a quarter radian (it then chases the rig's unmodelled lag, friction and encoder offsets)."""
    from rdip.design.apply import adaptive_settings
    from rdip.experiment.flight.loop import run_experiment
    from rdip.feedback.controller import TransitionController
    from rdip.feedforward.catalogue import Catalogue
    from rdip.rig.kinds import make_plant
    from rdip.rig.plant import get_profile

    tr = CAT.get(7)
    plain = solve_transition(TransitionProblem(tr, PARAMS), FAST)
    assert plain.verification.passed
    one = Catalogue("one", (tr,), "test")
    adaptive = load_design("adaptive")
    base = replace(adaptive, estimator=replace(adaptive.estimator, parameter_directions=0))
    schedules = {
        name: build_schedule(
            one,
            {7: plain.trajectory},
            PARAMS,
            holds=holds_for(d, PARAMS),
            options=ScheduleOptions(
                rate_noise=d.estimator.rate_noise,
                adaptive=adaptive_settings(d),
                drive_lag=d.controller.drive_lag,
            ),
        )
        for name, d in (("plain", base), ("adaptive", adaptive))
    }
    ph = next(p for p in schedules["adaptive"].phases if p.adaptive is not None)
    P = PARAMS
    rigs = {
        "nominal": P,
        "off": P.replace(L1=P.L1 * 1.05, M2=P.M2 * 0.95, l2=P.l2 * 1.05),
        "off the other way": P.replace(L1=P.L1 * 0.95, M2=P.M2 * 1.05, l2=P.l2 * 0.95),
    }
    profile = get_profile("rig")
    err, seen = {}, {}
    for rig_name, rig in rigs.items():
        for name, sch in schedules.items():
            ctl = TransitionController(sch, delay_steps=profile.delay_steps)
            estimates = record_estimates(ctl)
            plant = make_plant("builtin", rig, profile, tr.x0, np.random.default_rng(1))
            log = run_experiment(sch, plant, ctl, profile)
            assert log.fault_reason is None, (rig_name, name, log.fault_reason)
            k = slice(ph.start, ph.start + ph.n)
            err[rig_name, name] = float(np.abs(log.x_true[k, 0] - log.x_ref[k, 0]).max())
            if estimates:
                seen[rig_name] = estimates[-1]
    for rig_name in ("off", "off the other way"):
        assert err[rig_name, "adaptive"] < 0.6 * err[rig_name, "plain"], err
    assert err["nominal", "adaptive"] < 0.25, err
    p = P.vector()
    e = np.divide(rigs["off"].vector() - p, p, out=np.zeros_like(p), where=p != 0)
    truth = ph.adaptive.V.T @ e
    cos = seen["off"] @ truth / (np.linalg.norm(seen["off"]) * np.linalg.norm(truth))
    assert cos > 0.8, (seen["off"], truth)


def test_the_default_design_asks_no_more_than_the_simulated_rig_s_drive():
    from rdip.rig.plant import get_profile

    d = load_design(None)
    assert 0 < d.controller.drive_limit <= get_profile("rig").accel_limit


def test_a_run_with_set_records_the_field_in_its_design_file_and_hash(tmp_path, solve_cache):
    """`rdip run --set controller.latency_max=0`: the run flies the default design without its
    latency estimate and its folder says so (design.toml, summary.json's design and hash)."""
    import contextlib
    import io
    import json

    from rdip.cli.main import main

    out = tmp_path / "run"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(
            [
                "run",
                "--set",
                "controller.latency_max=0",
                "--out",
                str(out),
                "--cache",
                str(solve_cache),
            ]
        )
    assert rc == 0
    flown = load_design(out / "design.toml")
    want = with_sets(load_design(), ["controller.latency_max=0"])
    assert flown.controller.latency_max == 0.0 and flown.content_hash() == want.content_hash()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["design_hash"] == want.content_hash() != load_design().content_hash()
    assert "latency_max" not in summary["design"]["controller"]
    assert "(--set): controller.latency_max = 0.0" in summary["design"]["description"]


def test_a_bad_set_is_one_line_with_exit_code_2(capsys):
    from rdip.cli.main import main

    assert main(["design", "--set", "controller.latency_max=0.5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[controller] latency_max" in err


def test_the_docs_table_of_fields_is_the_schema_s():
    """docs/reference/design.md's table is `rdip design --fields` today."""
    from pathlib import Path

    docs = Path(__file__).resolve().parents[1] / "docs" / "reference" / "design.md"
    assert fields_table() in docs.read_text()
