"""MuJoCo as a second opinion on the equations of motion (issue 5, items 1-2).

The MJCF is built from the rig's geometry only (docs/reference/model.md); these tests compare MuJoCo's
accelerations with `rdip.dynamics` and show the comparison would catch a flipped convention.
"""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from rdip.core.model import dynamics  # noqa: E402
from rdip.core.params import Params  # noqa: E402
from rdip.rig.mujoco.drive import forward_accelerations  # noqa: E402
from rdip.rig.mujoco.mjcf import compile_model, rig_mjcf  # noqa: E402

N_STATES = 1000


def _random_states(rng, n):
    x = np.empty((n, 7))
    x[:, 0] = rng.uniform(-2 * np.pi, 2 * np.pi, n)
    x[:, 1:3] = rng.uniform(-2 * np.pi, 2 * np.pi, (n, 2))
    x[:, 3] = rng.uniform(-12, 12, n)
    x[:, 4:6] = rng.uniform(-30, 30, (n, 2))
    x[:, 6] = rng.uniform(-1, 1, n)
    u = rng.uniform(-120, 120, n)
    return x, u


def _mujoco_qacc(model, x, u):
    data = mujoco.MjData(model)
    return np.array(
        [forward_accelerations(model, data, xi, ui) for xi, ui in zip(x, u, strict=True)]
    )


def _rel_err(a, b):
    """Per sample: |a - b| / max(|b|, 1 rad/s^2), worst component."""
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0), axis=1)


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(20250605)
    return _random_states(rng, N_STATES)


def test_pendulum_accelerations_agree_with_the_model(samples):
    x, u = samples
    params = Params()
    qacc = _mujoco_qacc(compile_model(params), x, u)
    ref = dynamics(x, u, params)[:, 4:6]
    rel = _rel_err(qacc[:, 1:3], ref)
    assert rel.max() < 1e-6, f"worst relative disagreement {rel.max():.2e}"
    # the arm is driven exactly as prescribed
    np.testing.assert_allclose(qacc[:, 0], u, rtol=0, atol=1e-9)


def test_agreement_holds_for_perturbed_parameters(samples):
    """A different (physical) rig, with a negative r2 and no damping-free coincidences."""
    x, u = samples
    x, u = x[:200], u[:200]
    params = Params().replace(
        M1=0.2, l1=0.08, r1=0.15, r2=-0.01, Ixz1=-2e-4, Ixz2=3e-4, c1=1e-3, c2=5e-4, g=9.7
    )
    qacc = _mujoco_qacc(compile_model(params), x, u)
    rel = _rel_err(qacc[:, 1:3], dynamics(x, u, params)[:, 4:6])
    assert rel.max() < 1e-6


def test_inverse_dynamics_needs_no_pendulum_torque(samples):
    """mj_inverse at the model's accelerations: the pendulum joints need zero generalised force
    (they are unactuated) up to rounding; only the arm needs a torque."""
    x, u = samples
    params = Params()
    model = compile_model(params)
    data = mujoco.MjData(model)
    ref = dynamics(x[:300], u[:300], params)
    worst = 0.0
    for xi, fi in zip(x[:300], ref, strict=True):
        data.qpos[:] = xi[:3]
        data.qvel[:] = xi[3:6]
        data.qacc[:] = fi[3:6]
        mujoco.mj_inverse(model, data)
        # scale: the largest term of the pendulum equations, |M| |q_ddot| + gravity torque
        scale = 0.02 * np.abs(fi[3:6]).max() + params.g * (params.M1 + params.M2) * 0.3
        worst = max(worst, np.abs(data.qfrc_inverse[1:]).max() / scale)
    assert worst < 1e-9


def test_arm_inertia_does_not_enter(samples):
    x, u = samples
    a = _mujoco_qacc(compile_model(Params(), arm_mass=0.1), x[:100], u[:100])
    b = _mujoco_qacc(compile_model(Params(), arm_mass=5.0), x[:100], u[:100])
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(
    "mutation",
    ["flip_Ixz1", "flip_Ixz2", "alpha_axis_plus_x", "beta_axis_plus_x", "pend2_com_at_r2_neg"],
)
def test_a_wrong_convention_is_caught(samples, mutation):
    """The comparison is not vacuous: each plausible convention error breaks it by far more
    than the tolerance."""
    x, u = samples
    x, u = x[:200], u[:200]
    params = Params()
    if mutation == "flip_Ixz1":
        model = compile_model(params.replace(Ixz1=-params.Ixz1))
    elif mutation == "flip_Ixz2":
        model = compile_model(params.replace(Ixz2=-params.Ixz2))
    elif mutation == "pend2_com_at_r2_neg":
        model = compile_model(params.replace(r2=-params.r2))
    else:
        xml = rig_mjcf(params)
        name = mutation.split("_")[0]
        old = f'<joint name="{name}" type="hinge" axis="-1 0 0"'
        assert old in xml
        model = mujoco.MjModel.from_xml_string(
            xml.replace(old, f'<joint name="{name}" type="hinge" axis="1 0 0"')
        )
    qacc = _mujoco_qacc(model, x, u)
    rel = _rel_err(qacc[:, 1:3], dynamics(x, u, params)[:, 4:6])
    assert rel.max() > 1e-3


def test_friction_loss_only_with_coulomb_friction():
    """Without Coulomb friction the MJCF has no friction loss, no armature and MuJoCo's solver
    defaults (the model of before); with it, frictionloss on the joints that have it, the stiff
    friction time constant, the tight tolerance and the arm's armature."""
    from rdip.rig.mujoco.mjcf import ARM_ARMATURE

    plain = rig_mjcf(Params())
    assert 'frictionloss="0"' in plain and plain.count("frictionloss") == 1  # the default only
    assert 'armature="0" frictionloss' in plain and "tolerance" not in plain
    text = rig_mjcf(Params().replace(fc1=1e-5), timestep=2.5e-4)
    assert 'frictionloss="1e-05" solreffriction="0.0005 1"' in text
    assert text.count("frictionloss=") == 2  # the default and alpha's: beta has none
    assert f'armature="{ARM_ARMATURE!r}"' in text and 'tolerance="1e-15"' in text
    model = compile_model(Params().replace(fc1=1e-5, fc2=5e-6))
    np.testing.assert_array_equal(model.dof_frictionloss, [0.0, 1e-5, 5e-6])
    assert model.dof_armature[0] == ARM_ARMATURE and model.opt.tolerance == 1e-15
