"""The compiled loop (rdip.experiment.flight.compiled.run_experiment_compiled) against the Python
reference (rdip.experiment.flight.loop.run_experiment with SimulatedRig and TransitionController):
the same log, every field, to LOG_TOL (measured: bit for bit), and the same fault record.

By default on the shared two-transition run (tests/test_export_runfolder.py, a 15 s tour):
the rig profile, the ideal profile (no delay, no lag, no quantisation), encoder noise (slight,
and 10 counts, where the noise-aware gates widen), and safe stops (a saturated drive, a theta
limit the tour's arm swing exceeds, a weak drive behind 15 ms of unknown delay, theta noise
beyond the gates' cap). The paper's 65 s
tour (`rdip run`'s flight, seed 1) is marked slow: its cold solve takes about a minute
(shared with tests/test_c_controller.py through `solve_cache`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rdip.core.cbuild import compiler
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.design import load_design
from rdip.experiment.flight.compiled import choose_loop, run_experiment_compiled
from rdip.experiment.flight.kernel_order import _fma, emulated_gemv, kernel_order_matches
from rdip.experiment.flight.loop import run_experiment
from rdip.feedback.controller import TransitionController
from rdip.rig.kinds import make_plant
from rdip.rig.plant import Push, perturbed_params
from support import TIGHT_BOUND, two_transition_result

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc or $CC)")

LOG_TOL = 1e-12  # the bound; the measured difference is 0
FIELDS = ("y", "x_true", "x_est", "x_ref", "u", "u_actual", "mode", "transition")


def fly_both(res, profile=None, blas=True, **settings):
    """(Python log, compiled log) of res's schedule on its seeded rig (as `rdip run` draws it),
    under `profile` (default the run's) and controller `settings`."""
    profile = profile or res.profile
    sch, x0 = res.schedule, res.schedule.phases[0].x_ref[0]
    if not blas and not kernel_order_matches():
        pytest.skip(
            "numpy's OpenBLAS sums its small products in another order than rdip_loop.c's "
            "fallback emulates (rdip.experiment.flight.kernel_order); the loop calls numpy's own"
        )

    def rig():
        rng = np.random.default_rng(res.seed)
        return perturbed_params(res.params, profile.mismatch, rng), rng

    def ctl():
        return TransitionController(sch, delay_steps=profile.delay_steps, **settings)

    pp, rng = rig()
    py = run_experiment(sch, make_plant("builtin", pp, profile, x0, rng), ctl(), profile)
    pp, rng = rig()
    c = run_experiment_compiled(sch, pp, profile, x0, rng, ctl(), blas=blas)
    return py, c


def assert_same_log(py, c) -> float:
    """Every field within LOG_TOL, the fault the same; returns the largest difference."""
    worst = 0.0
    for f in FIELDS:
        a, b = getattr(py, f), getattr(c, f)
        assert a.shape == b.shape and a.dtype == b.dtype, f
        d = np.abs(a.astype(float) - b.astype(float))
        if d.size and d.max() > LOG_TOL:
            k = int(np.flatnonzero(d.reshape(len(d), -1).max(axis=1) > LOG_TOL)[0])
            pytest.fail(f"{f} differs by {d.max():.3g}, first at step {k}")
        worst = max(worst, float(d.max()) if d.size else 0.0)
    np.testing.assert_array_equal(py.t, c.t)
    assert c.fault_reason == py.fault_reason
    assert c.fault == py.fault
    return worst


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return two_transition_result(tmp_path_factory)[0]


@pytest.fixture(scope="module", params=["adaptive", "adaptive-tight"])
def adaptive(request, tmp_path_factory):
    """The two-transition run flown with adaptive tracking: the default design (c restarts
    at each transition) and the same with the estimate projected onto a tight ball
    (tests/support.TIGHT_BOUND)."""
    return request.param, two_transition_result(tmp_path_factory, request.param)[0]


@pytest.mark.parametrize("blas", [True, False], ids=["numpy-blas", "kernel-order"])
def test_the_compiled_loop_gives_the_python_log(small, blas):
    py, c = fly_both(small, blas=blas)
    np.testing.assert_array_equal(py.y, small.log.y)  # the reference is `rdip run`'s flight
    print(f"\nmax |compiled - Python| = {assert_same_log(py, c):.3g}")
    assert py.fault is None


@pytest.mark.parametrize("delay_steps", [1, 0], ids=["delay-1", "delay-0"])
@pytest.mark.parametrize("blas", [True, False], ids=["numpy-blas", "kernel-order"])
def test_adaptive_tracking_compiled_gives_the_python_log(adaptive, blas, delay_steps):
    """The parameter estimate c (update, law, prediction; restarted) in the C step:
    the same log as the Python loop, for both computation delays."""
    _, res = adaptive
    ads = [ph.adaptive for ph in res.schedule.phases if ph.kind == "transition"]
    assert all(a is not None and a.n_dir == 12 for a in ads)
    assert choose_loop("auto", "builtin", res.schedule) == "compiled"
    profile = dataclasses.replace(res.profile, delay_steps=delay_steps)
    py, c = fly_both(res, profile, blas=blas)
    if delay_steps == res.profile.delay_steps:
        np.testing.assert_array_equal(py.y, res.log.y)  # `rdip run`'s flight
    print(f"\nadaptive: max |compiled - Python| = {assert_same_log(py, c):.3g}")
    assert py.fault is None


@pytest.mark.parametrize("extra", [0, 12], ids=["no-latency", "12-ms-latency"])
def test_the_latency_estimate_compiled_gives_the_python_log(tmp_path_factory, extra):
    """The latency estimate (its scores, the switch, the prediction over 1 + L steps through
    phase changes, with adaptive tracking) in the C step: the same log as the Python loop,
    with no unknown latency and with 12 ms of it; the estimate moved in both. (The default
    design estimates a latency up to 20 ms.)"""
    res = two_transition_result(tmp_path_factory, "adaptive")[0]
    assert res.schedule.latency_max == 20
    assert choose_loop("auto", "builtin", res.schedule) == "compiled"
    profile = dataclasses.replace(res.profile, extra_delay_steps=extra)
    ctl = TransitionController(res.schedule, delay_steps=profile.delay_steps)
    sch, x0 = res.schedule, res.schedule.phases[0].x_ref[0]
    rng = np.random.default_rng(res.seed)
    pp = perturbed_params(res.params, profile.mismatch, rng)
    run_experiment(sch, make_plant("builtin", pp, profile, x0, rng), ctl, profile)
    # the drive's 3 ms lag reads as ~3 samples, which the law does not predict over (its
    # feedforward leads the lag); 12 more of latency read as ~15
    est = ctl.latency_estimate
    assert (2 <= est <= 5) if extra == 0 else (13 <= est <= 17), est
    assert res.schedule.latency_offset == 3 and ctl.latency == max(est - 3, 0)
    py, c = fly_both(res, profile)
    print(f"\nlatency: max |compiled - Python| = {assert_same_log(py, c):.3g}")
    assert py.fault is None


@pytest.mark.parametrize("delay_steps", [1, 0], ids=["delay-1", "delay-0"])
def test_the_friction_estimate_compiled_gives_the_python_log(tmp_path_factory, delay_steps):
    """The holds' Coulomb friction estimate and compensation (rdip.feedback.friction) in the C
    step, for both computation delays: 0.5 % of each pendulum's gravity torque in both joints,
    the same log as the Python loop, and the estimate moved."""
    from rdip.core.param_ranges import gravity_torque

    res = two_transition_result(tmp_path_factory, "adaptive")[0]
    assert any(ph.friction is not None for ph in res.schedule.phases)
    fc = tuple(0.005 * gravity_torque(res.params, j) for j in ("1", "2"))
    profile = dataclasses.replace(res.profile, coulomb=fc, delay_steps=delay_steps)
    py, c = fly_both(res, profile)
    print(f"\nfriction: max |compiled - Python| = {assert_same_log(py, c):.3g}")
    ctl = TransitionController(res.schedule, delay_steps=profile.delay_steps)
    sch, x0 = res.schedule, res.schedule.phases[0].x_ref[0]
    rng = np.random.default_rng(res.seed)
    pp = perturbed_params(res.params, profile.mismatch, rng)
    # The estimate along the flight (it fades in the last, stable EP0 hold): it must have moved
    # for the parity above to cover the compensation.
    trace, step = [], ctl.step

    def recorded(k, y):
        u = step(k, y)
        trace.append(ctl.friction)
        return u

    ctl.step = recorded
    run_experiment(sch, make_plant("builtin", pp, profile, x0, rng), ctl, profile)
    assert max(trace) > 0.2 * fc[1]


def test_the_tight_bound_acts_on_the_flight(tmp_path_factory):
    """The projection is exercised where the compiled loop is compared: bounded at
    TIGHT_BOUND, the estimate's compensation (K_c c, up to tens of rad/s^2 per unit c) moves
    the commands by more than the quantisation-scale differences of two flights."""
    tight = two_transition_result(tmp_path_factory, "adaptive-tight")[0]
    free = two_transition_result(tmp_path_factory, "adaptive")[0]
    for res, bound in (
        (tight, TIGHT_BOUND),
        (free, load_design("adaptive").estimator.parameter_bound),
    ):
        assert {ph.adaptive.bound for ph in res.schedule.phases if ph.adaptive} == {bound}
    assert tight.log.fault is None
    assert np.abs(tight.log.u - free.log.u).max() > 0.1  # rad/s^2


def test_adaptive_tracking_with_noise_and_a_safe_stop(tmp_path_factory):
    """Encoder noise (the filter's innovations through L_c) and a fault mid-transition (c stops
    being updated there): the same log and fault record."""
    res = two_transition_result(tmp_path_factory, "adaptive")[0]
    assert_same_log(*fly_both(res, dataclasses.replace(res.profile, noise_std=2e-4)))
    py, c = fly_both(res, theta_margin=-0.8)
    assert py.fault is not None and "could not be braked" in py.fault["reason"]
    assert_same_log(py, c)


def test_the_compiled_loop_refuses_tables_it_cannot_hold():
    """One line each: more parameter directions than the C estimate holds, a table not in
    numpy's layout."""
    from types import SimpleNamespace as NS

    from rdip.core.errors import RdipError
    from rdip.experiment.flight.compiled import MAX_DIR, _adaptive, max_directions

    def sch(*ads):
        return NS(phases=[NS(adaptive=a, label=f"transition {i}") for i, a in enumerate(ads)])

    def ad(nd):
        return NS(n_dir=nd)

    assert max_directions(sch(None, ad(12), None, ad(6))) == 12
    with pytest.raises(RdipError, match=f"holds 1 to {MAX_DIR}"):
        max_directions(sch(ad(MAX_DIR + 1)))
    with pytest.raises(RdipError, match="--loop compiled needs a schedule it holds"):
        choose_loop("compiled", "builtin", sch(ad(MAX_DIR + 1)))
    assert choose_loop("auto", "builtin", sch(ad(MAX_DIR + 1))) == "python"
    n, nd = 4, 3
    bad = NS(n_dir=nd, G=np.zeros((n, nd, 7)).transpose(0, 2, 1),
             K_c=np.zeros((n, nd)), L_c=np.zeros((n, nd, 3)))  # fmt: skip
    ph = NS(adaptive=bad, K=np.zeros((n, 7)), label="transition 3")
    with pytest.raises(RdipError, match=r"transition 3: adaptive table G .* not C-contiguous"):
        _adaptive(ph, [])


@pytest.mark.parametrize(
    "change",
    [
        {"name": "ideal", "quantise": False, "delay_steps": 0, "lag": 0.0, "accel_limit": np.inf},
        {"noise_std": 2e-4},
        {"noise_std": 10 * float(ENCODER_RESOLUTION[0])},  # the noise-aware gates at work
    ],
    ids=["ideal", "noise", "noise-10-counts"],
)
def test_other_profiles(small, change):
    profile = dataclasses.replace(small.profile, **change)
    assert_same_log(*fly_both(small, profile))


# Every imperfection of PlantProfile at once, and each of the loop's own alone: Coulomb friction
# beyond the plant's Params, encoder zero offsets (drawn from the same Generator before the noise),
# a drive gain, a delay the controller does not know (the ring buffer), pushes (one at sample 0,
# one at a time that is no whole sample, two on one sample in the order given).
PUSHES = (
    Push(0.0, 2, 0.3),
    Push(3.0004, 1, -0.6),
    Push(6.2, 2, 0.8),
    Push(6.2, 1, 0.25),
    Push(9.5, 1, 0.4),
)
IMPERFECT = {
    "every-field": {
        "coulomb": (3e-5, 1.5e-5),
        "encoder_offset": 2e-3,
        "actuator_gain": 1.04,
        "extra_delay_steps": 3,
        "pushes": PUSHES,
        "noise_std": 1e-4,
    },
    "extra-delay-only": {"extra_delay_steps": 12},
    "extra-delay-no-computation-delay": {"delay_steps": 0, "extra_delay_steps": 2},
    "pushes-only": {"pushes": PUSHES},
    "gain-and-friction": {"actuator_gain": 0.9, "coulomb": (1e-3, 5e-4)},
}


@pytest.mark.parametrize("name", list(IMPERFECT))
def test_the_plant_imperfections_give_the_python_log(small, name):
    profile = dataclasses.replace(small.profile, **IMPERFECT[name])
    py, c = fly_both(small, profile)
    worst = assert_same_log(py, c)
    print(
        f"\n{name}: max |compiled - Python| = {worst:.3g}; fault: {py.fault and py.fault['reason']}"
    )
    if profile.pushes:  # the pushes did happen: the true rates jump at their samples
        k = PUSHES[1].step
        assert k == 3001
        jump = py.x_true[k, 4] - py.x_true[k - 1, 4]
        assert abs(jump - PUSHES[1].dv) < 0.05, jump


@pytest.mark.parametrize(
    "case",
    [
        ("does not deliver", {"profile": {"accel_limit": 20.0}}),  # a saturated drive
        ("could not be braked", {"theta_margin": -0.8}),  # a limit the tour's arm swing exceeds
        # a 25 % drive 15 ms late: the latency search, its best latency in the reason
        ("latencies 0-20 ms searched", {"profile": {"accel_limit": 30.0, "extra_delay_steps": 15}}),
        # theta noise beyond the noise-aware gate's cap: the capped gate in the reason
        ("theta encoder reads", {"profile": {"noise_std": 30 * float(ENCODER_RESOLUTION[0])}}),
    ],
    ids=["saturated-drive", "theta-limit", "late-weak-drive", "noise-beyond-the-cap"],
)
def test_a_safe_stop_gives_the_same_fault_record(small, case):
    words, settings = case
    change = settings.pop("profile", None)
    profile = dataclasses.replace(small.profile, **change) if change else None
    py, c = fly_both(small, profile, **settings)
    assert py.fault is not None and words in py.fault["reason"], py.fault
    assert py.fault["at_rest_s"] is not None  # braked to rest, drive disabled
    assert_same_log(py, c)
    k = int(round(c.fault["at_rest_s"] / small.schedule.dt))
    assert not c.u[k:].any()  # stopped: u = 0


@pytest.fixture(scope="module")
def tour(tmp_path_factory, solve_cache):
    """The headline flight (`rdip run`: rig profile, seed 1, default solver settings)."""
    from rdip.cli.common import solve_inputs
    from rdip.cli.main import build_parser
    from rdip.design import load_design
    from rdip.experiment.tour.run import run_tour
    from rdip.rig.plant import get_profile

    root = tmp_path_factory.mktemp("fastloop-tour")
    args = build_parser().parse_args(
        ["run", "--out", str(root / "run"), "--cache", str(solve_cache)]
    )
    inp = solve_inputs(args)
    return run_tour(
        inp.params, inp.catalogue, get_profile("rig"), args.seed, inp.settings, inp.cache,
        inp.workers, continuous_gains=False, progress=lambda m: None,
        design=load_design("paper"),  # a quicker design than the default (adaptive: above)
    )  # fmt: skip


@pytest.mark.slow
def test_the_65_s_tour_compiled_gives_the_python_log(tour):
    assert len(tour.metrics) == 12 and tour.schedule.n_steps == 65000
    py, c = fly_both(tour)
    np.testing.assert_array_equal(py.x_true, tour.log.x_true)
    print(f"\n65 s tour: max |compiled - Python| = {assert_same_log(py, c):.3g}")


def test_the_kernel_order_emulation_rounds_an_fma_once():
    """The emulation of rdip_loop.c's fallback: an FMA is the exact a b + c rounded once
    (a plain multiply-add loses the 2^-60 here), and the 4-row group sums its lanes pairwise."""
    e = 2.0**-30
    assert _fma(1 + e, 1 - e, -1.0) == -(2.0**-60)
    assert (1 + e) * (1 - e) - 1.0 == 0.0
    A = np.array([[1.0, 2.0**-53, 2.0**-53, 0.0, 1.0]] * 4)
    x = np.ones(5)
    # lanes (1, 2^-53, 2^-53, 0) summed (p0 + p2) + (p1 + p3) = 1 + 2^-53 -> 1, tail fma -> 2
    assert np.array_equal(emulated_gemv(A, x), np.full(4, 2.0))
