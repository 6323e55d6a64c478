"""The imperfections of a real rig in the simulated plant (rdip.rig.plant.PlantProfile):
Coulomb friction beyond the plant's Params, encoder zero offsets, actuator gain, a delay the
controller does not know (the loop's ring buffer) and pushes; their defaults are the plant of
before (the compiled loop's agreement is in tests/test_fastloop.py, MuJoCo's in
tests/test_mujoco_plant.py). Also the regularisation rate of the Coulomb law against a much
finer integration."""

from __future__ import annotations

import dataclasses
import json
import types

import numpy as np
import pytest

from rdip.core.errors import RdipError
from rdip.core.hardware import ENCODER_CPR, ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.model import NX, energy, mass_matrix_form
from rdip.core.params import Params
from rdip.experiment.flight.loop import run_experiment
from rdip.rig.plant import (
    MAX_EXTRA_DELAY,
    RIG_COULOMB,
    RIG_ENCODER_OFFSET,
    PlantProfile,
    Push,
    get_profile,
    rig_params,
)
from rdip.rig.simulated import SimulatedRig, _step_function

HANGING = np.array([0.0, -np.pi, 0.0, 0.0, 0.0, 0.0, 0.0])
SWING = np.array([0.0, -np.pi + 0.5, 0.4, 0.0, 0.0, 0.0, 0.0])


def _fly(plant, n: int, u=0.0) -> np.ndarray:
    x = np.empty((n, NX))
    for k in range(n):
        plant.step(u(k) if callable(u) else u)
        x[k] = plant.state
    return x


# ---- the profile's fields -----------------------------------------------------------------------


def test_defaults_are_the_plant_of_before():
    p = PlantProfile("plain")
    assert p.coulomb == (0.0, 0.0) and p.encoder_offset == 0.0 and p.actuator_gain == 1.0
    assert p.extra_delay_steps == 0 and p.pushes == () and p.loop_delay == 0
    base = Params()
    assert rig_params(base, p) is base
    # Nothing is drawn from the generator: the random stream of every seeded run is unchanged.
    rng = np.random.default_rng(4)
    rig = SimulatedRig(
        Params(), dataclasses.replace(get_profile("rig"), encoder_offset=0.0), SWING, rng
    )
    rig.measure()
    assert rng.random() == np.random.default_rng(4).random()


def test_the_rig_profile_values():
    """About one count of each pendulum encoder (1.4 of alpha's, 0.7 of beta's), and Coulomb
    friction equal to the viscous torque c w at 4 - 5 rad/s."""
    rig = get_profile("rig")
    assert rig.encoder_offset == RIG_ENCODER_OFFSET
    counts = rig.encoder_offset / ENCODER_RESOLUTION[1:]
    np.testing.assert_allclose(counts, [np.sqrt(2), np.sqrt(0.5)])
    assert rig.coulomb == RIG_COULOMB
    rates = np.array(RIG_COULOMB) / [Params().c1, Params().c2]
    assert np.all((rates > 3) & (rates < 6)), rates
    assert rig.extra_delay_steps == 0 and rig.actuator_gain == 1.0 and rig.pushes == ()
    assert ENCODER_CPR[1:] == (8192, 4096)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"coulomb": (1e-5, -1e-6)}, "coulomb"),
        ({"coulomb": (1e-5,)}, "coulomb"),
        ({"coulomb": (float("nan"), 0.0)}, "coulomb"),
        ({"encoder_offset": -1e-3}, "encoder_offset"),
        ({"actuator_gain": 0.0}, "actuator_gain"),
        ({"actuator_gain": float("inf")}, "actuator_gain"),
        ({"extra_delay_steps": MAX_EXTRA_DELAY + 1}, "extra_delay_steps"),
        ({"extra_delay_steps": 1.5}, "extra_delay_steps"),
        ({"extra_delay_steps": True}, "extra_delay_steps"),
        ({"pushes": ({"t": 1.0, "joint": 1, "dv": 0.1},)}, "pushes"),
    ],
)
def test_bad_profile_fields_are_one_line_errors(change, needle):
    with pytest.raises(RdipError) as e:
        PlantProfile("bad", **change)
    assert needle in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("args", "needle"),
    [((-0.1, 1, 0.1), "t must"), ((1.0, 3, 0.1), "joint"), ((1.0, True, 0.1), "joint"),
     ((1.0, 1, float("nan")), "dv")],
)  # fmt: skip
def test_bad_pushes_are_one_line_errors(args, needle):
    with pytest.raises(RdipError, match=needle):
        Push(*args)


def test_push_sample_is_the_first_at_or_after_t():
    assert [Push(t, 1, 0.1).step for t in (0.0, 0.3, 1.0, 3.0004, 0.0009999999, 1e-3)] == [
        0, 300, 1000, 3001, 1, 1,
    ]  # fmt: skip


def test_as_dict_is_json_ready_and_reads_back():
    p = dataclasses.replace(
        get_profile("rig"), extra_delay_steps=2, actuator_gain=0.95,
        pushes=(Push(1.5, 2, -0.5), Push(2.0, 1, 0.25)),
    )  # fmt: skip
    d = json.loads(json.dumps(p.as_dict()))
    assert d["coulomb"] == list(RIG_COULOMB)
    assert d["pushes"] == [{"t": 1.5, "joint": 2, "dv": -0.5}, {"t": 2.0, "joint": 1, "dv": 0.25}]
    assert PlantProfile.from_dict(d) == p
    # A profile as run folders recorded it before these fields existed: today's plant.
    old = {k: v for k, v in get_profile("ideal").as_dict().items() if k in (
        "name", "quantise", "delay_steps", "lag", "accel_limit", "noise_std", "mismatch", "substeps"
    )}  # fmt: skip
    assert PlantProfile.from_dict(old) == get_profile("ideal")
    with pytest.raises(RdipError, match="unknown profile field 'coulombs'"):
        PlantProfile.from_dict({**d, "coulombs": [0, 0]})


# ---- what each does to the plant ----------------------------------------------------------------


def test_coulomb_beyond_params_is_friction_in_the_plant():
    """coulomb = (a, b) integrates exactly as a plant whose Params have fc1 = a, fc2 = b (bit for
    bit), the controller's Params untouched; and it takes energy out of a free swing."""
    extra = (3e-5, 2e-5)
    prof = dataclasses.replace(get_profile("ideal"), coulomb=extra)
    base = Params().replace(fc1=1e-5)
    a = SimulatedRig(base, prof, SWING, np.random.default_rng(0))
    b = SimulatedRig(base.replace(fc1=4e-5, fc2=2e-5), get_profile("ideal"), SWING, None)
    xa, xb = _fly(a, 3000), _fly(b, 3000)
    np.testing.assert_array_equal(xa, xb)
    assert a.params == base and rig_params(base, prof).fc1 == 4e-5
    plain = _fly(SimulatedRig(base, get_profile("ideal"), SWING, None), 3000)
    lost = energy(SWING) - energy(xa[-1]), energy(SWING) - energy(plain[-1])
    assert lost[0] > 1.5 * lost[1]


def test_encoder_offsets_are_drawn_once_and_added_before_quantisation():
    """Offsets uniform in [-b, b] on alpha and beta (never on theta), the same on every sample,
    drawn from the plant's generator at construction; the reading is the quantised true angle
    plus offset."""
    b = 5e-3
    prof = dataclasses.replace(get_profile("rig"), encoder_offset=b, coulomb=(0.0, 0.0))
    seen = []
    for seed in range(200):
        rng = np.random.default_rng(seed)
        rig = SimulatedRig(Params(), prof, HANGING, rng)
        y = rig.measure()
        offsets = np.random.default_rng(seed).uniform(-b, b, 2)
        true = HANGING[:3] + np.concatenate([[0.0], offsets])
        np.testing.assert_array_equal(y, np.round(true / ENCODER_RESOLUTION) * ENCODER_RESOLUTION)
        np.testing.assert_array_equal(rig.measure(), y)  # constant: nothing new drawn
        seen.append(offsets)
    seen = np.array(seen)
    assert np.all(np.abs(seen) <= b) and seen.min() < -0.9 * b and seen.max() > 0.9 * b


@pytest.mark.parametrize("gain", [0.8, 1.25])
def test_actuator_gain_scales_the_command_before_the_limit(gain):
    prof = dataclasses.replace(get_profile("ideal"), actuator_gain=gain, accel_limit=120.0)
    rig = SimulatedRig(Params(), prof, HANGING, None)
    for u in (10.0, -50.0, 110.0, -200.0):
        rig.step(u)
        assert rig.u_actual == float(np.clip(gain * u, -120.0, 120.0))


def test_a_push_is_a_joint_rate_impulse():
    """From rest hanging, a push of dv on pendulum 1 at t = 0.05 s: the rate jumps by dv at
    sample 50 exactly (not before), the kinetic energy there is 1/2 m11 dv^2 of the mass
    matrix at that pose; a push on joint 2 moves the relative rate beta_dot."""
    for joint, idx in ((1, 4), (2, 5)):
        dv = 0.7
        prof = dataclasses.replace(get_profile("ideal"), pushes=(Push(0.05, joint, dv),))
        rig = SimulatedRig(Params(), prof, HANGING, None)
        x = np.vstack([HANGING, _fly(rig, 100)])
        assert np.abs(x[:50, 4:6]).max() < 1e-12  # at rest (sin(-pi) is 1e-16, not 0)
        assert abs(x[50, idx] - dv) < 1e-12 and abs(x[50, 9 - idx]) < 1e-12
        M, _, _ = mass_matrix_form(x[50])
        E = energy(x[50]) - energy(HANGING)
        assert E == pytest.approx(0.5 * M[joint - 1, joint - 1] * dv**2, rel=1e-9)
    # A push at t = 0 acts on the start state.
    rig = SimulatedRig(
        Params(), dataclasses.replace(prof, pushes=(Push(0.0, 1, 0.2),)), HANGING, None
    )
    assert rig.state[4] == 0.2


def _loop_of(delay_steps: int, extra: int, n: int = 30):
    """run_experiment on a recording plant and a controller that commands u_k = k + 1: the
    commands the plant received."""
    received = []

    class Plant:
        state, u_actual = np.zeros(NX), 0.0

        def measure(self):
            return np.zeros(3)

        def step(self, u):
            received.append(u)

    class Controller:
        x_est = x_ref = np.zeros(NX)
        mode, drive_enabled, fault_reason, fault = "hold", True, None, None

        def step(self, k, y):
            return float(k + 1)

    phase = types.SimpleNamespace(transition=None)
    schedule = types.SimpleNamespace(n_steps=n, dt=SAMPLE_PERIOD, at=lambda k: (phase, k))
    prof = PlantProfile("t", delay_steps=delay_steps, extra_delay_steps=extra)
    run_experiment(schedule, Plant(), Controller(), prof)
    return np.array(received)


@pytest.mark.parametrize(("delay_steps", "extra"), [(0, 0), (1, 0), (1, 4), (0, 3), (1, 50)])
def test_the_loop_delays_commands_by_the_computation_and_the_extra_delay(delay_steps, extra):
    got = _loop_of(delay_steps, extra, n=80)
    d = int(bool(delay_steps)) + extra
    expect = np.array([k + 1 - d if k >= d else 0.0 for k in range(80)])
    np.testing.assert_array_equal(got, expect)


# ---- the regularisation of the Coulomb law ------------------------------------------------------


@pytest.mark.parametrize("scale", [1.0, 100.0])
def test_rk4_at_1_khz_resolves_the_coulomb_law(scale):
    """A 10 s free swing with the rig's Coulomb friction (and 100 times it, 1 % of pendulum 1's
    gravity torque): the plant's 4 RK4 substeps per 1 ms sample agree with 64 substeps to
    1e-9 rad (measured 6.5e-11 and 6.9e-10; without friction 2.0e-11): COULOMB_RATE is slow
    enough for the step and the law stays stable."""
    p = Params().replace(fc1=scale * RIG_COULOMB[0], fc2=scale * RIG_COULOMB[1]).vector()
    out = {}
    for sub in (4, 64):
        f = _step_function(sub, False)
        z = np.append(SWING, 0.0)
        traj = np.empty((10_000, 2))
        for k in range(10_000):
            z = np.asarray(f(z, 0.0, p, 1e-9)).ravel()
            traj[k] = z[1:3]
        out[sub] = traj
    err = np.abs(out[4] - out[64]).max()
    print(f"\nCoulomb x{scale:g}: 4 vs 64 substeps {err:.2e} rad over 10 s")
    assert err < 1e-9


def test_parameter_mismatch_draws_nothing_for_zero_coulomb_friction():
    """perturbed_params draws one factor per physical field; with fc1 = fc2 = 0 it draws none
    for them (the 18 of before: every seeded run keeps its parameters), with Coulomb friction
    it perturbs it like any other field."""
    from rdip.rig.plant import perturbed_params

    rng = np.random.default_rng(9)
    # +-1e-5: never a redraw (pendulum 1's triangle inequality holds with a 5.7e-4 margin)
    p = perturbed_params(Params(), 1e-5, rng)
    ref = np.random.default_rng(9)
    factors = 1 + ref.uniform(-1e-5, 1e-5, 18)
    assert rng.random() == ref.random()  # exactly 18 draws
    physical = [n for n in Params.names() if n not in ("g", "fc1", "fc2")]
    ratios = [getattr(p, n) / getattr(Params(), n) for n in physical]
    np.testing.assert_allclose(ratios, factors, rtol=1e-14)
    assert p.fc1 == p.fc2 == 0.0
    q = perturbed_params(Params().replace(fc1=1e-5, fc2=5e-6), 0.05, np.random.default_rng(9))
    assert q.fc1 != 1e-5 and abs(q.fc1 / 1e-5 - 1) <= 0.05 and abs(q.fc2 / 5e-6 - 1) <= 0.05
