"""The kinematic drive and the MuJoCo plant (issue 5, items 1 and 3)."""

import dataclasses
import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from rdip.core.equilibria import equilibrium_by_name  # noqa: E402
from rdip.core.errors import RdipError  # noqa: E402
from rdip.core.hardware import ENCODER_RESOLUTION, SAMPLE_PERIOD  # noqa: E402
from rdip.core.model import energy  # noqa: E402
from rdip.core.params import Params  # noqa: E402
from rdip.rig.kinds import PLANT_KINDS, make_plant  # noqa: E402
from rdip.rig.mujoco.drive import arm_torque  # noqa: E402
from rdip.rig.mujoco.mjcf import compile_model  # noqa: E402
from rdip.rig.mujoco.plant import MujocoRig  # noqa: E402
from rdip.rig.plant import (  # noqa: E402
    RIG_COULOMB,
    PlantProfile,
    Push,
    get_profile,
    perturbed_params,
)
from rdip.rig.simulated import SimulatedRig  # noqa: E402

X0 = np.array([0.1, -np.pi + 0.3, 0.2, 0.5, -1.0, 2.0, 0.01])


def test_prescribed_acceleration_holds_at_every_rk4_stage():
    """Record theta_ddot at each stage MuJoCo evaluates: all equal u to ~1e-9."""
    model = compile_model(Params())
    data = mujoco.MjData(model)
    data.qpos[:] = X0[:3]
    data.qvel[:] = X0[3:6]
    M = np.zeros((3, 3))
    u = 37.5
    seen = []

    def control(m, d):
        d.ctrl[0] = arm_torque(m, d, u, M)

    mujoco.set_mjcb_control(control)
    try:
        for _ in range(20):
            mujoco.mj_step(model, data)
            # the stage-0 forward of the next step: qacc is that stage's result
            seen.append(float(data.qacc[0]))
        mujoco.mj_forward(model, data)
        seen.append(float(data.qacc[0]))
    finally:
        mujoco.set_mjcb_control(None)
    np.testing.assert_allclose(seen, u, rtol=0, atol=1e-9)


def test_arm_moves_exactly_as_a_double_integrator():
    """With no lag the arm's motion over a sample is exactly quadratic in time: RK4 reproduces
    it only if theta_ddot = u held at all four stages of all substeps."""
    rig = MujocoRig(Params(), get_profile("ideal"), X0, np.random.default_rng(0))
    th, thd, it = X0[0], X0[3], X0[6]
    for k in range(500):
        u = 40.0 * math.sin(0.01 * k)
        rig.step(u)
        it += th * SAMPLE_PERIOD + thd * SAMPLE_PERIOD**2 / 2 + u * SAMPLE_PERIOD**3 / 6
        th += thd * SAMPLE_PERIOD + u * SAMPLE_PERIOD**2 / 2
        thd += u * SAMPLE_PERIOD
    s = rig.state
    assert abs(s[3] - thd) < 1e-9 and abs(s[0] - th) < 1e-9 and abs(s[6] - it) < 1e-9


def test_actuator_lag_and_saturation():
    """u_actual follows the first-order lag of the saturated command."""
    prof = PlantProfile("t", lag=0.003, accel_limit=120.0)
    rig = MujocoRig(Params(), prof, X0, np.random.default_rng(0))
    for k in range(1, 11):
        rig.step(500.0)  # saturates at 120
        exact = 120.0 * -math.expm1(-k * SAMPLE_PERIOD / prof.lag)
        assert abs(rig.u_actual - exact) < 1e-6 * 120.0


def _frictionless(name: str) -> PlantProfile:
    """Profile `name` without its Coulomb friction (the built-in and MuJoCo laws differ)."""
    return dataclasses.replace(get_profile(name), coulomb=(0.0, 0.0))


@pytest.mark.parametrize("profile", ["ideal", "rig", "imperfect"])
def test_open_loop_matches_the_builtin_plant(profile):
    """Same parameters, same command sequence, 2 s open loop through large swings: the two
    independent integrations of the full nonlinear dynamics agree to ~1e-9. 'imperfect': the
    rig with a drive gain of 1.07 and three pushes (MuJoCo applies them as the built-in plant
    does: same sample, same joint rate); Coulomb friction is compared on its own below."""
    prof = _frictionless("rig" if profile == "imperfect" else profile)
    if profile == "imperfect":
        pushes = (Push(0.0, 1, 0.5), Push(0.7, 2, -1.5), Push(1.3, 1, 2.0))
        prof = dataclasses.replace(prof, actuator_gain=1.07, pushes=pushes)
    rng = np.random.default_rng(3)
    commands = rng.uniform(-100, 100, 2000)
    a = MujocoRig(Params(), prof, X0, np.random.default_rng(0))
    b = SimulatedRig(Params(), prof, X0, np.random.default_rng(0))
    np.testing.assert_array_equal(a.measure(), b.measure())  # the same offsets drawn
    alpha = []
    for u in commands:
        a.step(u)
        b.step(u)
        alpha.append(b.state[1])
    np.testing.assert_allclose(a.state, b.state, rtol=0, atol=1e-8)
    assert abs(a.u_actual - b.u_actual) < 1e-9
    assert np.ptp(alpha) > 0.5  # the pendulums really swung


@pytest.mark.parametrize("scale", [1.0, 100.0], ids=["rig", "100x-rig"])
def test_coulomb_friction_matches_the_builtin_plant(scale):
    """A free swing (arm at rest, pendulum 1 0.5 rad and pendulum 2 0.4 rad from hanging) for
    10 s with the rig profile's Coulomb friction (1e-5, 5e-6 N m) or 100 times it, MuJoCo's
    `frictionloss` (a soft constraint) against the model's fc tanh(w / 0.01 rad/s): the energy
    the friction takes agrees to 1e-5 relative (1e-4 at 100x; measured 1.5e-6, 8.4e-5), the
    angles to 2e-5 rad (1e-3; measured 6.9e-6, 5.2e-4); the two regularisations differ only
    near the reversals. MuJoCo's arm stays at rest (the armature of the frictional MJCF): |theta|
    below 1e-8 (1e-6) rad. The friction is not negligible: it takes 1.7 (150) times the energy
    the viscous friction does."""
    fc = tuple(scale * c for c in RIG_COULOMB)
    prof = dataclasses.replace(get_profile("ideal"), coulomb=fc)
    x0 = np.array([0.0, -np.pi + 0.5, 0.4, 0.0, 0.0, 0.0, 0.0])
    plants = [k(Params(), p, x0, np.random.default_rng(0)) for k, p in (
        (MujocoRig, prof), (SimulatedRig, prof), (SimulatedRig, get_profile("ideal"))
    )]  # fmt: skip
    x = np.empty((3, 10_000, 7))
    for k in range(10_000):
        for i, plant in enumerate(plants):
            plant.step(0.0)
            x[i, k] = plant.state
    lost = [energy(x0, Params()) - energy(xi[-1], Params()) for xi in x]
    coulomb = lost[1] - lost[2]  # what the Coulomb friction took (built-in)
    rel = abs(lost[0] - lost[1]) / lost[1]
    d = np.abs(x[0] - x[1])[:, 1:3].max()
    print(
        f"\nCoulomb x{scale:g}: energy lost MuJoCo {lost[0]:.5e} J, built-in {lost[1]:.5e} J "
        f"(rel {rel:.2e}; Coulomb's share {coulomb:.3e} J, viscous {lost[2]:.3e} J); max angle "
        f"difference {d:.2e} rad; MuJoCo |theta| <= {np.abs(x[0, :, 0]).max():.1e} rad"
    )
    assert coulomb > (1.5 if scale == 1 else 100) * lost[2]
    assert rel < (1e-5 if scale == 1 else 1e-4)
    assert d < (2e-5 if scale == 1 else 1e-3)
    assert np.abs(x[0, :, 0]).max() < (1e-8 if scale == 1 else 1e-6)


def test_encoders_quantise_like_the_builtin_plant():
    prof = get_profile("rig")
    a = MujocoRig(Params(), prof, X0, np.random.default_rng(0))
    b = SimulatedRig(Params(), prof, X0, np.random.default_rng(0))
    ya, yb = a.measure(), b.measure()
    np.testing.assert_array_equal(ya, yb)
    counts = ya / (2 * np.pi / np.array([20000, 8192, 4096]))
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)


def test_make_plant_mujoco_swings_like_the_builtin_plant_and_reads_the_same_encoders():
    """make_plant('mujoco' | 'builtin') with a perturbed rig, a lagged actuator and noisy
    quantised encoders: one second from EP0 with alpha 0.1 rad off, the arm rocked by
    u = 20 cos(4 pi t). Both plants run classical RK4 at the profile's 0.25 ms step on the same
    equations (MuJoCo's from the MJCF geometry, the built-in from the Lagrangian), so their
    states differ by rounding only (measured <= 2e-13), and with equal seeds every encoder
    reading, noise and quantisation included, is identical."""
    prof = PlantProfile("noisy rig", quantise=True, lag=0.003, accel_limit=120.0, noise_std=2e-4)
    params = perturbed_params(Params(), 0.03, np.random.default_rng(11))
    x0 = equilibrium_by_name("EP0").state.copy()
    x0[1] += 0.1
    u = 20.0 * np.cos(4 * np.pi * np.arange(1000) * SAMPLE_PERIOD)
    plants = {k: make_plant(k, params, prof, x0, np.random.default_rng(5)) for k in PLANT_KINDS}
    assert type(plants["mujoco"]) is MujocoRig and type(plants["builtin"]) is SimulatedRig
    nominal = make_plant("builtin", Params(), prof, x0, np.random.default_rng(5))
    y = {k: np.empty((u.size, 3)) for k in plants}
    x = {k: np.empty((u.size, 7)) for k in plants}
    x_nominal = np.empty((u.size, 7))
    for k, uk in enumerate(u):
        for kind, plant in plants.items():
            y[kind][k] = plant.measure()
            plant.step(uk)
            x[kind][k] = plant.state
        nominal.step(uk)
        x_nominal[k] = nominal.state
    np.testing.assert_allclose(x["mujoco"], x["builtin"], rtol=0, atol=1e-10)
    assert abs(plants["mujoco"].u_actual - plants["builtin"].u_actual) < 1e-12
    np.testing.assert_array_equal(y["mujoco"], y["builtin"])
    counts = y["mujoco"] / ENCODER_RESOLUTION
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    # The readings are the true angles quantised after the seeded noise: within noise + 1/2 count.
    err = np.abs(y["builtin"][1:] - x["builtin"][:-1, :3])
    assert np.all(err < 5 * prof.noise_std + ENCODER_RESOLUTION / 2)
    # The comparison says something: both links swing, and the plant uses the parameters it is
    # given (the nominal rig ends up 0.04 .. 0.6 rad or rad/s away).
    assert np.ptp(x["builtin"][:, 1]) > 0.1 and np.ptp(x["builtin"][:, 2]) > 0.1
    assert np.abs(x_nominal - x["builtin"])[:, 1:3].max() > 0.01
    with pytest.raises(RdipError, match="unknown plant"):
        make_plant("bullet", Params(), prof, x0, None)


def test_callback_is_restored():
    """The drive installs MuJoCo's (global) control callback only while it steps."""
    rig = MujocoRig(Params(), get_profile("rig"), X0, np.random.default_rng(0))
    rig.step(1.0)
    assert mujoco.get_mjcb_control() is None
