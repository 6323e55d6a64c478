"""Parameter estimation (issue 6, paper section 2.3): recordings synthesised by the package's
own simulated rig from known parameters, with encoder quantisation and noise, are identified back;
so are recordings made by MuJoCo (independent physics); (Ixx, c, m, l) are not identifiable
jointly; `rdip identify` / `rdip excite` end to end."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.identify import (
    DOUBLE,
    SINGLE,
    Recording,
    arm_input_from_commands,
    arm_input_from_recording,
    chirp,
    free_decay,
    identify,
    pendulum_invariants,
    single_pendulum_coefficients,
    write_recording,
)
from rdip.identify.experiments import write_commands
from rdip.identify.synthetic import synthesise
from support import PENDULUM_1, rdip_command

# "A user's rig": not the paper's values, which serve as the prior.
TRUE = Params().replace(Ixx1=1.1e-3, c1=3.0e-6, Ixx2=9.3e-4, c2=1.5e-6)
PRIOR = Params()
Q_ALPHA = 2 * math.pi / 8192


def _within(est, name, truth, n_sigma):
    value, se = est.derived[name]
    assert abs(value - truth) < n_sigma * se, (name, value, truth, se)
    return se / abs(truth)


def test_single_pendulum_free_decay():
    """20 s free decay from 0.4 rad, 8192-CPR quantisation: Ixx1 within 1 % (it is far better),
    z1, z2 within 4 standard errors, the fit at the quantisation noise floor."""
    rec = synthesise(TRUE, free_decay(20.0), -math.pi + 0.4, single=True)
    est = identify(rec, SINGLE, PRIOR, ("Ixx1", "c1"), arm_input_from_recording(rec))
    assert est.identifiable and not est.statements
    assert est.value("Ixx1") == pytest.approx(TRUE.Ixx1, rel=0.01)
    assert est.value("Ixx1") == pytest.approx(TRUE.Ixx1, rel=1e-4)
    z = single_pendulum_coefficients(TRUE)
    assert _within(est, "z1_1", z["z1"], 4) < 1e-5
    assert _within(est, "z2_1", z["z2"], 4) < 0.01
    assert est.value("c1") == pytest.approx(TRUE.c1, rel=0.01)
    assert est.rms["alpha"] == pytest.approx(Q_ALPHA / math.sqrt(12), rel=0.2)
    assert est.params.Ixx1 == est.value("Ixx1") and est.params.M2 == PRIOR.M2


def test_single_pendulum_chirp_with_noise_and_input_from_theta():
    """Arm chirp 0.5 -> 2 Hz, Gaussian noise 0.3 mrad on every encoder, the arm input taken from
    the recorded (quantised, noisy) theta by Savitzky-Golay differentiation."""
    exc = chirp(0.04, 0.5, 2.0, 12.0, settle=4.0)
    rng = np.random.default_rng(7)
    rec = synthesise(TRUE, exc, -math.pi, rng=rng, noise_std=3e-4, single=True)
    assert np.ptp(rec.alpha) > 0.3  # the chirp really swings the pendulum
    est = identify(rec, SINGLE, PRIOR, ("Ixx1", "c1"), arm_input_from_recording(rec))
    assert est.identifiable
    assert est.value("Ixx1") == pytest.approx(TRUE.Ixx1, rel=0.01)
    z = single_pendulum_coefficients(TRUE)
    # The differentiated input's errors bias the estimates beyond the (input-exact) standard
    # errors: z1 still to 1e-4, the very light damping z2 only to ~10 % (docs/reference/identification.md),
    # and the estimator says so.
    assert est.derived["z1_1"][0] == pytest.approx(z["z1"], rel=1e-4)
    assert est.derived["z2_1"][0] == pytest.approx(z["z2"], rel=0.15)
    assert any("differentiated" in s for s in est.statements)
    # Same record, the command sequence as the input: also within the errors.
    est_c = identify(rec, SINGLE, PRIOR, ("Ixx1", "c1"), arm_input_from_commands(rec, exc.t, exc.u))
    assert est_c.value("Ixx1") == pytest.approx(TRUE.Ixx1, rel=0.01)
    _within(est_c, "z2_1", z["z2"], 4)


def test_double_pendulum_free_decay_gives_pendulum2():
    """Pendulum 1 known; Ixx2 and c2 from 10 s of double-pendulum free decay, the prior for
    pendulum 2 off by 5 % (Ixx2) and 27 % (c2)."""
    rng = np.random.default_rng(8)
    rec = synthesise(TRUE, free_decay(10.0), -math.pi + 0.3, 0.4, rng=rng, noise_std=1e-4)
    prior = TRUE.replace(Ixx2=PRIOR.Ixx2, c2=PRIOR.c2)
    est = identify(rec, DOUBLE, prior, ("Ixx2", "c2"), arm_input_from_recording(rec))
    assert est.identifiable
    assert est.value("Ixx2") == pytest.approx(TRUE.Ixx2, rel=0.01)
    inv = pendulum_invariants(TRUE.vector(), "double")
    _within(est, "z1_2", inv["z1_2"], 4)
    assert _within(est, "z2_2", inv["z2_2"], 4) < 0.02
    assert set(est.derived) == {"z1_2", "z2_2"}


def _equal_z_set(p: Params, mass: float, com: float) -> Params:
    """Another (M1, l1, Ixx1, c1) with the same z1 = m g l / (Ixx + m l^2), z2 = c / (Ixx + m l^2)."""
    z = single_pendulum_coefficients(p)
    inertia = mass * p.g * com / z["z1"]
    return p.replace(M1=mass, l1=com, Ixx1=inertia - mass * com**2, c1=z["z2"] * inertia)


def test_equal_z1_z2_give_the_same_record_and_joint_estimation_is_rank_deficient():
    other = _equal_z_set(TRUE, mass=0.25, com=0.06)
    assert other.Ixx1 / TRUE.Ixx1 > 1.2 and other.c1 / TRUE.c1 > 1.1
    exc = free_decay(8.0)
    a0 = -math.pi + 0.4
    recs = [synthesise(p, exc, a0, single=True, quantise=False) for p in (TRUE, other)]
    assert np.abs(recs[0].alpha - recs[1].alpha).max() < 1e-8
    # ... while a change of Ixx1 alone (z1 changes) is plainly visible: the test can fail.
    moved = synthesise(TRUE.replace(Ixx1=1.01 * TRUE.Ixx1), exc, a0, single=True, quantise=False)
    assert np.abs(moved.alpha - recs[0].alpha).max() > 1e-2
    rec = synthesise(TRUE, exc, a0, single=True)
    free = ("Ixx1", "c1", "M1", "l1")
    est = identify(rec, SINGLE, PRIOR, free, arm_input_from_recording(rec))
    assert not est.identifiable
    assert est.singular_values[-2] / est.singular_values[0] < 1e-7  # two null directions
    (statement,) = [s for s in est.statements if s.startswith("NOT IDENTIFIABLE")]
    assert all(n in statement for n in free) and "rank 4 of 6" in statement
    # The identifiable combinations are still determined.
    z = single_pendulum_coefficients(TRUE)
    assert est.derived["z1_1"][0] == pytest.approx(z["z1"], rel=1e-5)


def test_standard_errors_agree_with_the_scatter_over_noise_seeds():
    """Six 5 s free decays with 1 mrad noise (different seeds): the empirical spread of Ixx1
    and c1 agrees with the mean reported standard error (chi-square band for 6 samples)."""
    values, ses = [], []
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        rec = synthesise(
            TRUE, free_decay(5.0), -math.pi + 0.4, rng=rng, noise_std=1e-3, single=True
        )
        est = identify(rec, SINGLE, PRIOR, ("Ixx1", "c1"), arm_input_from_recording(rec))
        values.append([est.value("Ixx1"), est.value("c1")])
        ses.append([est.std_error("Ixx1"), est.std_error("c1")])
    values, ses = np.array(values), np.array(ses)
    spread = np.sqrt(np.mean((values - [TRUE.Ixx1, TRUE.c1]) ** 2, axis=0))
    ratio = spread / ses.mean(axis=0)
    assert np.all((ratio > 0.35) & (ratio < 1.9)), ratio


# ---- a recording from independent physics -------------------------------------------------------


def _record_on_mujoco(params, exc, alpha0, beta0=0.0, single=False) -> Recording:
    """Record `exc` on the MuJoCo plant (rdip.rig.mujoco) with quantised encoders, from rest at
    (0, alpha0, beta0); sample k is read before u_k is applied (as `synthesise` does)."""
    rec = synthesise(params, exc, alpha0, beta0, single=single, plant="mujoco")
    assert rec.source.startswith("MuJoCo")
    return rec


MUJOCO_EXPERIMENTS = {
    # name: (excitation, alpha0, beta0, single, free, input from the commands)
    "pendulum1-free-decay": (free_decay(20.0), -math.pi + 0.4, 0.0, True, ("Ixx1", "c1"), False),
    "pendulum1-arm-chirp": (
        chirp(0.04, 0.5, 2.0, 12.0, settle=4.0),
        -math.pi,
        0.0,
        True,
        ("Ixx1", "c1"),
        True,
    ),
    "pendulum2-free-decay": (free_decay(10.0), -math.pi + 0.3, 0.4, False, ("Ixx2", "c2"), False),
}


@pytest.mark.parametrize("name", list(MUJOCO_EXPERIMENTS))
def test_identification_recovers_the_parameters_of_a_mujoco_recording(name):
    """The record comes from MuJoCo integrating the MJCF rig (not from the model being fitted),
    read through 20,000 / 8,192 / 4,096 CPR encoders; the estimator fits the package's reduced
    model with the masses and CoM distances given (the paper's procedure). Free decays of
    pendulum 1 alone and of the double pendulum, and pendulum 1 driven by an arm chirp (MuJoCo's
    arm follows the commands through its own inverse dynamics). The estimates land within 4
    standard errors of the truth; the standard errors are set by encoder quantisation (measured
    6e-7 .. 3.4e-6 relative for Ixx, 0.12 .. 0.8 % for c), the errors measured <= 2.7e-6 (Ixx)
    and <= 0.44 % (c, the arm chirp): within 2e-5 and 2 %. The fit residual is the
    quantisation noise q / sqrt(12) of each fitted encoder: the model explains MuJoCo's motion
    to below one count."""
    pytest.importorskip("mujoco")
    exc, alpha0, beta0, single, free, from_commands = MUJOCO_EXPERIMENTS[name]
    rec = _record_on_mujoco(TRUE, exc, alpha0, beta0, single=single)
    if single:
        model, prior = SINGLE, PRIOR
    else:  # pendulum 1 known (identified first), pendulum 2 from the paper's values
        model, prior = DOUBLE, TRUE.replace(Ixx2=PRIOR.Ixx2, c2=PRIOR.c2)
    assert all(getattr(prior, n) != getattr(TRUE, n) for n in free)  # the prior is off
    arm = (
        arm_input_from_commands(rec, exc.t, exc.u)
        if from_commands
        else arm_input_from_recording(rec)
    )
    est = identify(rec, model, prior, free, arm)
    assert est.identifiable and not est.statements, est.statements
    inertia, friction = free
    for n, rel in ((inertia, 2e-5), (friction, 0.02)):
        truth = getattr(TRUE, n)
        assert abs(est.value(n) - truth) < 4 * est.std_error(n), (n, est.value(n), truth)
        assert est.value(n) == pytest.approx(truth, rel=rel), n
    for channel in model.outputs:
        q = 2 * math.pi / {"alpha": 8192, "beta": 4096}[channel]
        assert est.rms[channel] == pytest.approx(q / math.sqrt(12), rel=0.2), channel
    if from_commands:
        assert np.ptp(rec.theta) > 0.05 and np.ptp(rec.alpha) > 0.3  # the arm swung it


# ---- command line -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chirp_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ident")
    assert (
        rdip_command(
            "excite",
            "chirp",
            "--duration",
            "10",
            "--amplitude",
            "0.04",
            "--f0",
            "0.5",
            "--f1",
            "2",
            "--settle",
            "4",
            "--out",
            str(folder / "cmd.csv"),
        )
        == 0
    )
    from rdip.identify.experiments import read_commands

    _t, u = read_commands(folder / "cmd.csv")
    exc = chirp(0.04, 0.5, 2.0, 10.0, settle=4.0)
    np.testing.assert_allclose(u, exc.u, atol=1e-8)
    rec = synthesise(TRUE, exc, -math.pi, rng=np.random.default_rng(2), single=True)
    write_recording(folder / "rec.csv", rec)
    return folder


def test_cli_identify_writes_a_usable_parameter_file(chirp_files, capsys):
    out = chirp_files / "rig.toml"
    rc = rdip_command(
        "identify",
        str(chirp_files / "rec.csv"),
        *PENDULUM_1,
        "--input",
        str(chirp_files / "cmd.csv"),
        "--out",
        str(out),
        "--figure",
        str(chirp_files / "fit.png"),
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "Ixx1" in text and "z2_1" in text and "fit RMS" in text
    params = Params.from_toml(out)
    assert params.Ixx1 == pytest.approx(TRUE.Ixx1, rel=0.01)
    assert params.c1 == pytest.approx(TRUE.c1, rel=0.05)
    assert params.replace(Ixx1=PRIOR.Ixx1, c1=PRIOR.c1, fc1=PRIOR.fc1) == PRIOR
    prov = tomllib.loads(out.read_text())["provenance"]
    # The arm chirp swings the pendulum up and lets it decay: the amplitude changes enough to
    # tell Coulomb from viscous friction apart (rdip.identify.coulomb), so fc1 is estimated by
    # default, and the rig has none: within 4 standard errors of 0 (measured 2.7: quantisation
    # is no white noise), a few % of the rig profile's 1e-5 N m.
    assert prov["estimated"][:3] == ["Ixx1", "c1", "fc1"] and prov["fixed"] == ["M1", "l1"]
    assert abs(params.fc1) < 4 * prov["std_error_fc1"] and params.fc1 < 5e-7
    assert prov["estimate_Ixx1"] == params.Ixx1
    # The recorded standard error is the quantisation-limited one (measured 1.3e-6 relative)
    # and covers the actual error (measured 2.1 standard errors).
    assert 0 < prov["std_error_Ixx1"] < 1e-4 * params.Ixx1
    assert abs(params.Ixx1 - TRUE.Ixx1) < 4 * prov["std_error_Ixx1"]
    corr = np.array(prov["correlation"])
    assert corr.shape == (5, 5) and np.allclose(np.diag(corr), 1.0)
    assert 0 < prov["fit_rms_alpha_rad"] < Q_ALPHA and prov["identifiable"] is True
    assert (chirp_files / "fit.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(RdipError, match="exists"):
        rdip_command(
            "identify",
            str(chirp_files / "rec.csv"),
            *PENDULUM_1,
            "--out",
            str(out),
        )


def test_cli_identify_refuses_unidentifiable_and_bad_input(chirp_files, tmp_path):
    rec = synthesise(TRUE, free_decay(5.0), -math.pi + 0.4, single=True)
    write_recording(tmp_path / "decay.csv", rec)
    base = ["identify", str(tmp_path / "decay.csv"), "--mass", "0.187", "--com", "0.072"]
    out = tmp_path / "p.toml"
    with pytest.raises(RdipError, match="no parameter file written: NOT IDENTIFIABLE"):
        rdip_command(*base, "--pendulum", "1", "--free", "Ixx1,c1,M1,l1", "--out", str(out))
    assert not out.exists()
    with pytest.raises(RdipError, match="needs t,theta,alpha,beta"):
        rdip_command(*base, "--pendulum", "2", "--out", str(out))
    with pytest.raises(RdipError, match="unknown parameter"):
        rdip_command(*base, "--pendulum", "1", "--free", "Ixx9", "--out", str(out))
    with pytest.raises(SystemExit) as stop:  # refused while the options are parsed
        rdip_command(
            "identify",
            str(tmp_path / "decay.csv"),
            "--pendulum",
            "1",
            "--mass",
            "-1",
            "--com",
            "0.072",
            "--out",
            str(out),
        )
    assert stop.value.code == 2
    shifted = type(rec)(rec.t, rec.theta, rec.alpha + math.pi, None)
    write_recording(tmp_path / "zero_down.csv", shifted)
    with pytest.raises(RdipError, match="subtract pi"):
        rdip_command(
            "identify",
            str(tmp_path / "zero_down.csv"),
            *PENDULUM_1,
            "--out",
            str(out),
        )
    assert not out.exists()


def test_cli_identify_reads_encoder_counts(tmp_path):
    rec = synthesise(TRUE, free_decay(6.0), -math.pi + 0.4, single=True)
    counts = np.column_stack(
        [
            rec.t,
            *(np.round(v / (2 * math.pi / c)) for v, c in ((rec.theta, 20000), (rec.alpha, 8192))),
        ]
    )
    lines = ["t,theta,alpha"] + [f"{r[0]:.3f},{int(r[1])},{int(r[2])}" for r in counts]
    (tmp_path / "counts.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "p.toml"
    assert (
        rdip_command(
            "identify",
            str(tmp_path / "counts.csv"),
            *PENDULUM_1,
            "--cpr",
            "--out",
            str(out),
        )
        == 0
    )
    assert Params.from_toml(out).Ixx1 == pytest.approx(TRUE.Ixx1, rel=0.01)


def test_cli_excite_checks_limits(tmp_path, capsys):
    with pytest.raises(RdipError, match="exceeds the rig's limits"):
        rdip_command(
            "excite", "sine", "--amplitude", "0.5", "--freq", "2", "--out", str(tmp_path / "x.csv")
        )
    assert not (tmp_path / "x.csv").exists()
    assert (
        rdip_command(
            "excite",
            "sine",
            "--amplitude",
            "0.3",
            "--freq",
            "1.29",
            "--duration",
            "10",
            "--out",
            str(tmp_path / "res.csv"),
        )
        == 0
    )
    assert "swing above the horizontal" in capsys.readouterr().out  # driving at resonance
    assert (
        rdip_command("excite", "free-decay", "--duration", "3", "--out", str(tmp_path / "fd.csv"))
        == 0
    )
    write_commands(tmp_path / "fd2.csv", free_decay(3.0))
    assert (tmp_path / "fd.csv").read_text().splitlines()[-1] == (
        tmp_path / "fd2.csv"
    ).read_text().splitlines()[-1]
