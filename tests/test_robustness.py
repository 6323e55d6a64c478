"""The robustness benchmark (rdip.experiment.studies.robustness*, docs/reference/robustness.md): its axes give
the documented levels and change one thing each; the one-transition schedules fly the tour's
gains; the nominal rig succeeds and a level that must break the controller fails; the score and
tolerance are what their definitions say; the same seed gives the same results on every
executor.

The flights use transitions 11 and 12 (EP0 -> EP3 -> EP0), solved once with the quick settings
of test_scaling into the session's solve cache.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest

from rdip.core.errors import ParamsError
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.core.param_ranges import gravity_torque
from rdip.core.params import Params
from rdip.experiment.studies import robustness as R
from rdip.experiment.studies import robustness_axes as A
from rdip.experiment.studies.robustness_score import Sweep, summarise, tolerance
from rdip.rig.plant import PlantProfile, Push


def quiet(_msg: str) -> None:
    pass


@pytest.fixture(scope="module")
def plan(two_transition_plan):
    return two_transition_plan


@pytest.fixture(scope="module")
def inputs(plan) -> R.RobustnessInputs:
    return R.RobustnessInputs(R.transition_schedules(plan), Params(), A.base_profile(), 0)


# ---- the axes ----------------------------------------------------------------------------------


def test_the_axes_give_the_documented_levels():
    lv = {a.name: a.levels for a in A.AXES}
    assert A.AXIS_NAMES == ("parameters", "delay", "noise", "lag", "gain", "friction", "pushes")
    np.testing.assert_allclose(lv["parameters"], -25 + 2.5 * np.arange(21))
    np.testing.assert_allclose(lv["delay"], np.arange(21))
    np.testing.assert_allclose(lv["noise"], np.arange(11))
    np.testing.assert_allclose(lv["lag"], np.arange(21))
    np.testing.assert_allclose(lv["gain"], 0.8 + 0.02 * np.arange(21), atol=1e-12)
    np.testing.assert_allclose(lv["friction"], 0.1 * np.arange(11), atol=1e-12)
    np.testing.assert_allclose(lv["pushes"], 0.25 * np.arange(9))
    nominal = {a.name: a.nominal for a in A.AXES}
    assert nominal == dict.fromkeys(A.AXIS_NAMES, 0.0) | {"lag": 3.0, "gain": 1.0}
    for a in A.AXES:  # each axis holds its nominal level, and the rig's 3 ms lag is the lag's
        assert a.nominal in a.levels
        assert a.random == (a.name in ("noise", "pushes"))
    assert A.get_axis("lag").nominal == A.base_profile().lag * 1000
    assert A.SWEPT_PARAMETERS == tuple(n for n in Params.names() if n not in ("g", "fc1", "fc2"))
    assert len(A.SWEPT_PARAMETERS) == 18
    assert A.quick_axis(A.get_axis("lag")).levels == (0.0, 3.0, 20.0)
    assert A.quick_axis(A.get_axis("parameters")).levels == (-25.0, 0.0, 25.0)


def test_the_nominal_plant_is_the_rig_without_its_random_draws():
    from rdip.rig.plant import get_profile

    rig, base = get_profile("rig"), A.base_profile()
    assert base.mismatch == 0.0 and base.encoder_offset == 0.0
    assert replace(rig, mismatch=0.0, encoder_offset=0.0) == base
    assert base.quantise and base.delay_steps == 1 and base.lag == 0.003


def _changed(a: PlantProfile, b: PlantProfile) -> set[str]:
    return {f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)}


def test_a_level_changes_its_axis_alone():
    """Each axis's level reaches the plant as its own field, in SI units, nothing else."""
    p, base = Params(), A.base_profile()
    timing = A.FlightTiming(2.0, 2.5, 7.0)
    rng = np.random.default_rng(0)
    q, prof = A.apply(A.get_axis("parameters"), -10.0, p, base, rng, timing, "l2")
    assert prof == base and q.l2 == pytest.approx(0.9 * p.l2)
    assert {n for n in p.names() if getattr(p, n) != getattr(q, n)} == {"l2"}
    want = {
        "delay": (7.0, "extra_delay_steps", 7),
        "noise": (4.0, "noise_std", 4 * ENCODER_RESOLUTION[0]),
        "lag": (12.0, "lag", 0.012),
        "gain": (0.86, "actuator_gain", 0.86),
    }
    for name, (level, field, value) in want.items():
        q, prof = A.apply(A.get_axis(name), level, p, base, rng, timing)
        assert q is p and _changed(base, prof) == {field}
        assert getattr(prof, field) == pytest.approx(value)
    _, prof = A.apply(A.get_axis("friction"), 0.5, p, base, rng, timing)
    assert _changed(base, prof) == {"coulomb"}
    for k in (0, 1):  # added to the rig's own friction: 0.5 % of M g l
        extra = prof.coulomb[k] - base.coulomb[k]
        assert extra == pytest.approx(0.005 * gravity_torque(p, str(k + 1)))


def test_pushes_land_mid_transition_and_early_in_the_hold():
    timing = A.FlightTiming(2.0, 2.5, 7.0)  # judged over [6, 7) s
    p, base, axis = Params(), A.base_profile(), A.get_axis("pushes")
    seen = set()
    for seed in range(40):
        _, prof = A.apply(axis, 1.5, p, base, np.random.default_rng(seed), timing)
        first, second = prof.pushes
        assert all(isinstance(x, Push) and abs(x.dv) == 1.5 for x in prof.pushes)
        assert 2.0 + 0.25 * 2.5 <= first.t <= 2.0 + 0.75 * 2.5
        assert 4.5 + 0.1 <= second.t <= 4.5 + 0.3
        seen |= {(x.joint, np.sign(x.dv)) for x in prof.pushes}
        assert _changed(base, prof) == {"pushes"}
    assert seen == {(1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)}  # both pendulums, both ways
    _, prof = A.apply(axis, 0.0, p, base, np.random.default_rng(0), timing)
    assert prof.pushes == ()


def test_levels_that_are_no_rigid_body_are_not_flown():
    p = Params()
    axis = A.get_axis("parameters")
    jobs, unphysical = R.cases([axis], [11, 12], 3, p)
    for name in A.SWEPT_PARAMETERS:
        for e in axis.levels:
            try:
                p.replace(**{name: getattr(p, name) * (1 + e / 100)})
                physical = True
            except ParamsError:
                physical = False
            assert (e in unphysical.get(name, [])) == (not physical)
            flown = [c for c in jobs if c.parameter == name and c.level == e]
            assert len(flown) == (2 if physical else 0)  # a deterministic axis: one trial
    # pendulum 1 is planar (Iyy1 = Ixx1 + Izz1 to 0.06 %): Iyy1 cannot grow, Ixx1 not shrink
    assert unphysical["Iyy1"] == [e for e in axis.levels if e > 0]
    assert unphysical["Ixx1"] == [e for e in axis.levels if e < 0]
    with pytest.raises(ParamsError, match="Iyy1"):
        A.apply(axis, 2.5, p, A.base_profile(), np.random.default_rng(0), None, "Iyy1")


# ---- the score ---------------------------------------------------------------------------------


def test_tolerance_is_the_largest_range_around_nominal_that_succeeds():
    T, F = True, False
    assert tolerance([0, 1, 2, 3, 4, 5], 0, [T, T, T, F, T, T]) == (2, False)
    # around a nominal inside the sweep: a failure on either side ends it
    assert tolerance([0, 1, 2, 3, 4, 5, 6], 3, [T, T, T, T, T, T, F]) == (2, False)
    assert tolerance([0, 1, 2, 3, 4, 5, 6], 3, [F, T, T, T, T, T, T]) == (2, False)
    # levels not flown do not count; a sweep without a failure reaches its end
    assert tolerance([-2, -1, 0, 1, 2], 0, [None, None, T, T, T]) == (2, True)
    assert tolerance([0, 1, 2], 0, [F, T, T]) == (None, False)


def _result(axis, level, n, ok, parameter="", trial=0):
    return R.CaseResult(R.Case(axis, parameter, level, trial, n), ok, 0.0, None)


def test_scores_are_the_means_of_their_definitions():
    lag = replace(A.get_axis("lag"), levels=(0.0, 3.0, 20.0))
    noise = replace(A.get_axis("noise"), levels=(0.0, 5.0))
    par = replace(A.get_axis("parameters"), levels=(-25.0, 0.0, 25.0))
    res = [
        *(_result("lag", v, n, v != 20.0 or n == 11) for v in lag.levels for n in (11, 12)),
        *(
            _result("noise", v, n, v == 0.0 or t == 0, trial=t)
            for v in noise.levels
            for n in (11, 12)
            for t in range(2)
        ),
    ]
    for name in A.SWEPT_PARAMETERS:  # M1 fails at +25 % on transition 12; Iyy1 +25 % unflown
        for v in par.levels:
            if name == "Iyy1" and v > 0:
                continue
            for n in (11, 12):
                res.append(
                    _result("parameters", v, n, not (name == "M1" and v > 0 and n == 12), name)
                )
    study = summarise([par, lag, noise], res, {"Iyy1": [25.0]}, [11, 12], 0, 2)
    s_lag, s_noise, s_par = (study.axis(n).sweep for n in ("lag", "noise", "parameters"))
    assert s_lag.score == pytest.approx(5 / 6) and s_lag.tolerance == 3.0 and not s_lag.at_end
    np.testing.assert_array_equal(s_lag.rates, [[1, 1], [1, 1], [1, 0]])
    assert s_noise.score == pytest.approx(6 / 8) and s_noise.tolerance == 0.0
    np.testing.assert_array_equal(s_noise.rates, [[1, 1], [0.5, 0.5]])
    per = study.axis("parameters").parameters
    assert per["M1"].score == pytest.approx(5 / 6) and per["M1"].tolerance == 0.0
    assert per["Iyy1"].score == 1.0 and per["Iyy1"].unphysical == (25.0,)
    assert per["Iyy1"].tolerance == 25.0 and per["Iyy1"].at_end
    assert s_par.score == pytest.approx((17 + 5 / 6) / 18) and s_par.tolerance == 0.0
    assert np.isclose(s_par.rates[2, 1], 16 / 17)  # Iyy1 not flown: the mean of 17
    assert study.score == pytest.approx(np.mean([s_par.score, s_lag.score, s_noise.score]))
    assert isinstance(s_lag, Sweep)


# ---- the flights -------------------------------------------------------------------------------


def test_a_one_transition_schedule_flies_the_tours_gains(plan):
    """Each transition alone flies exactly the tables the tour flies for it: its reference,
    TVLQR gains, ZOH models and Kalman gains; its holds the tour's hold gains."""
    tour = plan.schedule
    schedules = R.transition_schedules(plan)
    assert list(schedules) == [11, 12]
    tables = ("x_ref", "u_ref", "K", "Ad", "Bd", "L")
    for number, s in schedules.items():
        assert [p.kind for p in s.phases] == ["hold", "transition", "hold"]
        one = s.phases[1]
        (ref,) = [p for p in tour.phases if p.transition == number]
        for name in tables:
            np.testing.assert_array_equal(getattr(one, name), getattr(ref, name), err_msg=name)
        assert one.equilibrium == ref.equilibrium and one.n == ref.n
        assert (one.u_max, one.theta_max) == (ref.u_max, ref.theta_max)
        for hold in (s.phases[0], s.phases[2]):
            eq = hold.equilibrium
            theirs = [p for p in tour.phases if p.kind == "hold" and p.equilibrium == eq]
            assert theirs, eq.name
            for name in ("K", "Ad", "Bd", "L"):
                np.testing.assert_array_equal(getattr(hold, name), getattr(theirs[0], name))
        # the hold before, the transition, the hold to the end of the tour's cycle
        assert one.start * s.dt == pytest.approx(R.HOLD_BEFORE)
        assert s.n_steps == one.start + round(tour.cycle / s.dt)
        timing = R.flight_timing(s)
        assert timing.end_of_cycle == pytest.approx(s.duration)


def test_the_nominal_rig_succeeds_and_a_breaking_level_fails(inputs):
    """So the benchmark's verdicts can fail: a 30 % drive and a 40 ms unknown delay break the
    loop; the nominal rig does not."""
    for n in (11, 12):
        ok = R.fly_case(inputs, R.Case("gain", "", 1.0, 0, n))
        assert ok.success and ok.fault is None and ok.error < 0.05
        for case in (R.Case("gain", "", 0.3, 0, n), R.Case("delay", "", 40.0, 0, n)):
            bad = R.fly_case(inputs, case)
            assert not bad.success, case
            assert bad.fault is not None or bad.error >= 0.05


def test_same_seed_same_results_on_every_executor(inputs):
    noise = replace(A.get_axis("noise"), levels=(0.0, 2.0))
    pushes = replace(A.get_axis("pushes"), levels=(0.0, 1.0))
    run = R.run_robustness
    serial, _ = run(inputs, [noise, pushes], 2, 1, "serial", progress=quiet)
    local, _ = run(inputs, [noise, pushes], 2, 2, "local", progress=quiet)
    assert len(serial) == 2 * 2 * 2 * 2
    assert [(r.case, r.success, r.error, r.fault) for r in serial] == [
        (r.case, r.success, r.error, r.fault) for r in local
    ]
    other, _ = run(replace(inputs, seed=1), [noise], 2, 1, "serial", progress=quiet)
    mine = {r.case: r.error for r in serial}
    noisy = [r for r in other if r.case.level > 0]
    assert any(r.error != mine[r.case] for r in noisy)  # another seed: other noise
    assert all(r.error == mine[r.case] for r in other if r.case.level == 0)  # nothing drawn


def test_the_python_loop_gives_the_same_verdicts(inputs):
    """The benchmark flies the compiled loop; the Python loop (the reference) agrees to the bit
    on a flight with pushes, an unknown delay and encoder noise."""
    cases = (R.Case("pushes", "", 1.0, 1, 11), R.Case("delay", "", 9.0, 0, 12))
    cases += (R.Case("noise", "", 3.0, 1, 12),)
    python = replace(inputs, loop="python")
    for case in cases:
        a, b = R.fly_case(inputs, case), R.fly_case(python, case)
        assert (a.success, a.error, a.fault) == (b.success, b.error, b.fault), case
