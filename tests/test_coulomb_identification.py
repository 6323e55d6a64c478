"""Coulomb friction in identification (rdip.identify.coulomb): a free decay long enough for the
amplitude envelope to bend (Coulomb friction takes it down linearly, viscous friction
exponentially) gives fc and c apart, each within its standard errors; a rig without Coulomb
friction gives an estimate consistent with 0; a record that cannot tell them apart keeps fc at
its prior and says so; leaving real Coulomb friction out biases c. Recordings from the package's
simulated rig and from MuJoCo (whose `frictionloss` is another regularisation of dry friction)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from rdip.core.params import Params
from rdip.identify import (
    COULOMB_FREE,
    DEFAULT_FREE,
    DOUBLE,
    SINGLE,
    arm_input_from_recording,
    free_decay,
    identify,
    identify_with_coulomb,
)
from rdip.identify.synthetic import synthesise
from rdip.rig.plant import RIG_COULOMB
from support import PENDULUM_1, rdip_command

# A user's rig with the rig profile's Coulomb friction in both joints.
TRUE = Params().replace(Ixx1=1.1e-3, c1=3.0e-6, Ixx2=9.3e-4, c2=1.5e-6, fc1=RIG_COULOMB[0])
Q_ALPHA = 2 * math.pi / 8192
LONG = (60.0, 1.5)  # s, rad from hanging: the decay that separates the two frictions


def _decay(params, length, deflection, plant="builtin"):
    rec = synthesise(params, free_decay(length), -math.pi + deflection, single=True, plant=plant)
    return rec, arm_input_from_recording(rec)


def _default_fit(rec, arm):
    return identify_with_coulomb(rec, SINGLE, Params(), DEFAULT_FREE[1], COULOMB_FREE[1], arm)


def _assert_within(est, name, truth, n_sigma=3.0):
    err = est.value(name) - truth
    assert abs(err) < n_sigma * est.std_error(name), (name, est.value(name), truth)
    return err / est.std_error(name)


@pytest.mark.parametrize("plant", ["builtin", "mujoco"])
def test_a_long_free_decay_gives_coulomb_and_viscous_friction(plant):
    """60 s from 1.5 rad, 8192-CPR quantisation: fc1 and c1 within 3 standard errors of the
    truth, each standard error below 1 % (measured 0.2 % and 0.08 %; 0.86 and 0.86 standard
    errors off on the built-in plant, 0.24 and 0.24 on MuJoCo); the fit at the quantisation floor;
    the statements say how strongly the two are coupled (correlation -1.000 to 3 digits)."""
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    rec, arm = _decay(TRUE, *LONG, plant=plant)
    est = _default_fit(rec, arm)
    assert est.names[:3] == ("Ixx1", "c1", "fc1") and est.identifiable
    off = [_assert_within(est, n, getattr(TRUE, n)) for n in ("fc1", "c1", "Ixx1")]
    print(f"\n{plant}: fc1, c1, Ixx1 off by {', '.join(f'{v:+.2f}' for v in off)} std errors")
    for n in ("fc1", "c1"):
        assert est.std_error(n) < 0.01 * getattr(TRUE, n)
    assert est.rms["alpha"] == pytest.approx(Q_ALPHA / math.sqrt(12), rel=0.2)
    assert est.params.fc1 == est.value("fc1") and est.params.c1 == est.value("c1")
    assert any("c1 and fc1 are correlated" in s for s in est.statements)
    assert not any("not estimated" in s or "consistent with 0" in s for s in est.statements)


def test_a_rig_without_coulomb_friction_gives_an_estimate_consistent_with_0():
    rec, arm = _decay(TRUE.replace(fc1=0.0), *LONG)
    est = _default_fit(rec, arm)
    assert "fc1" in est.names
    assert abs(est.value("fc1")) < 2 * est.std_error("fc1")
    assert est.std_error("fc1") < 0.01 * RIG_COULOMB[0]  # a rig's Coulomb friction would show
    _assert_within(est, "c1", TRUE.c1)
    assert any(s.startswith("fc1 = ") and "consistent with 0" in s for s in est.statements)


def test_leaving_coulomb_friction_out_biases_the_viscous_estimate():
    """The same record fitted with c1 alone: c1 takes the Coulomb loss and lands 40 % above the
    truth (measured +41 %), tens of thousands of its (now optimistic) standard errors off."""
    rec, arm = _decay(TRUE, *LONG)
    est = identify(rec, SINGLE, Params(), ("Ixx1", "c1"), arm)
    bias = (est.value("c1") - TRUE.c1) / est.std_error("c1")
    print(f"\nc1 without fc1: {est.value('c1'):.4g} (truth {TRUE.c1:.4g}), {bias:+.0f} std errors")
    assert est.value("c1") > 1.3 * TRUE.c1 and bias > 1000


def test_a_short_decay_keeps_fc_at_its_prior_and_says_why():
    """8 s from 0.3 rad: fitted together, c1 w and fc1 have standard errors beyond the friction
    torque itself; the result is the fit of Ixx1, c1 alone, to the bit, with the reason."""
    rec, arm = _decay(TRUE.replace(fc1=0.0), 8.0, 0.3)
    est = _default_fit(rec, arm)
    alone = identify(rec, SINGLE, Params(), ("Ixx1", "c1"), arm)
    assert est.names == alone.names and "fc1" not in est.names
    np.testing.assert_array_equal(est.values, alone.values)
    (why,) = [s for s in est.statements if s.startswith("fc1 not estimated")]
    assert "does not tell Coulomb from viscous friction apart" in why and "kept at 0 N m" in why
    assert est.params.fc1 == 0.0
    _assert_within(est, "c1", TRUE.c1)


def test_pendulum_2_coulomb_friction_from_a_double_pendulum_decay():
    """Pendulum 1 known (with its Coulomb friction); Ixx2, c2 and fc2 from 60 s of double
    free decay from (0.3, 0.4) rad with 0.1 mrad encoder noise: fc2 and c2 within 3 standard
    errors, each standard error below 3 %."""
    truth = TRUE.replace(fc2=RIG_COULOMB[1])
    rng = np.random.default_rng(8)
    rec = synthesise(truth, free_decay(60.0), -math.pi + 0.3, 0.4, rng=rng, noise_std=1e-4)
    prior = truth.replace(Ixx2=Params().Ixx2, c2=Params().c2, fc2=0.0)
    arm = arm_input_from_recording(rec)
    est = identify_with_coulomb(rec, DOUBLE, prior, DEFAULT_FREE[2], COULOMB_FREE[2], arm)
    assert est.names[:3] == ("Ixx2", "c2", "fc2")
    for n in ("fc2", "c2"):
        _assert_within(est, n, getattr(truth, n))
        assert est.std_error(n) < 0.03 * getattr(truth, n)


def test_cli_excite_record_identify_writes_the_coulomb_friction(tmp_path, capsys):
    truth_file, cmd, rec, out = (tmp_path / n for n in ("t.toml", "c.csv", "r.csv", "p.toml"))
    TRUE.to_toml(truth_file)
    assert rdip_command("excite", "free-decay", "--duration", "60", "--out", str(cmd)) == 0
    argv = ["record", str(cmd), "--pendulum", "1", "--alpha0", "1.5", "--params", str(truth_file)]
    assert rdip_command(*argv, "--out", str(rec)) == 0
    argv = ["identify", str(rec), *PENDULUM_1]
    assert rdip_command(*argv, "--out", str(out)) == 0
    text = capsys.readouterr().out
    assert "and fc1 where the record separates it" in text and "fc1" in text.split("correlation")[0]
    p = Params.from_toml(out)
    prov = tomllib.loads(out.read_text())["provenance"]
    assert prov["estimated"][:3] == ["Ixx1", "c1", "fc1"]
    assert p.fc1 == prov["estimate_fc1"]
    assert abs(p.fc1 - TRUE.fc1) < 3 * prov["std_error_fc1"] < 0.03 * TRUE.fc1
    assert p.content_hash() != p.replace(fc1=0.0).content_hash()
