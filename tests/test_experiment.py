"""`rdip run` end to end: the 65 s, 12-transition tour on the ideal simulated rig through
`rdip.cli.main.main`, and the run folder it writes (rdip.experiment.tour.run's module docstring lists it)."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.core.equilibria import wrap_angle
from rdip.core.params import Params
from rdip.design import load_design
from rdip.design.apply import holds_for
from rdip.experiment.flight.loop import MODES
from rdip.feedback.discretize import zoh
from rdip.feedback.schedule import command_ceiling
from rdip.feedforward.catalogue import load_catalogue

CAT = load_catalogue()
DT = 1e-3
N_STEPS = 65_000
NAMES = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")
EXPERIMENT_HEADER = ",".join(
    ["t", "mode", "transition", "theta_meas", "alpha_meas", "beta_meas"]
    + [f"{n}_est" for n in NAMES]
    + [f"{n}_ref" for n in NAMES]
    + [f"{n}_true" for n in NAMES]
    + ["u", "u_actual"]
)
COL = {name: i for i, name in enumerate(EXPERIMENT_HEADER.split(","))}
GAINS_HEADER = "t,K1,K2,K3,K4,K5,K6,K7"
DESIGN = load_design(None)  # what `rdip run` flies without --design


HOLDS = holds_for(DESIGN, Params())  # its hold at every equilibrium, by name


def command_limit(tr) -> float:
    """The controller's |u| clip during `tr` [rad/s^2] under the default design."""
    return command_ceiling(
        tr.limits.u_max, DESIGN.controller.command_limit, DESIGN.controller.drive_limit
    )


@pytest.fixture(scope="module")
def run(tmp_path_factory, solve_cache):
    root = tmp_path_factory.mktemp("rdip-run")
    out_dir = root / "run"
    argv = [
        "run",
        "--out",
        str(out_dir),
        "--profile",
        "ideal",
        "--no-continuous-gains",
        "--workers",
        "2",
        "--cache",
        str(solve_cache),
    ]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue(), out_dir


@pytest.fixture(scope="module")
def experiment(run):
    path = run[3] / "experiment.csv"
    with path.open() as f:
        header = f.readline().rstrip("\n")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def test_run_exits_zero_and_reports_twelve_successes(run):
    rc, out, err, _ = run
    assert rc == 0, err[-2000:]
    assert "12/12 transitions succeeded" in out
    assert "FAULT" not in out
    assert "wrote the run record to" in out
    assert "profile 'ideal'" in err


def test_run_folder_holds_every_documented_file(run):
    out_dir = run[3]
    expected = {
        "params.toml",
        "plant_params.toml",
        "experiment.csv",
        "summary.json",
        "summary.txt",
        "figure10_gains.png",
        "figure11_tour.png",
        "holds.json",
        "modes.json",
        "report.html",
    }
    for tr in CAT:
        kk = f"{tr.number:02d}"
        expected |= {
            f"transition_{kk}.csv",
            f"transition_{kk}.json",
            f"transition_{kk}_gains.csv",
            f"transition_{kk}_gains.json",
        }
    present = {p.name for p in out_dir.iterdir()}
    missing = expected - present
    assert not missing, sorted(missing)
    for name in expected:
        assert (out_dir / name).stat().st_size > 0, name
    # --no-continuous-gains: the comparison files are not written (rather than empty).
    assert not any(n.endswith("_gains_continuous.csv") for n in present)
    for png in ("figure10_gains.png", "figure11_tour.png"):
        assert (out_dir / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Written atomically: no staging leftovers next to the folder.
    assert sorted(p.name for p in out_dir.parent.iterdir()) == ["run"]


def test_summary_json_says_success_for_all_twelve(run):
    out_dir = run[3]
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["success"] is True
    assert summary["fault"] is None
    assert summary["profile"]["name"] == "ideal"
    # Ideal profile: no mismatch, so the rig runs the controller's own parameters.
    assert summary["plant_params_hash"] == summary["params_hash"]
    # The compiled loop's build (or load) is timed apart from the flight it is not part of.
    timings = summary["timings"]
    assert timings["loop"] == "compiled" and timings["loop_build_s"] >= 0
    assert timings["real_time_factor"] == pytest.approx(65.0 / timings["experiment_s"])
    trs = summary["transitions"]
    assert len(trs) == 12
    assert [t["number"] for t in trs] == [tr.number for tr in CAT]  # flight order
    for t, tr in zip(trs, CAT, strict=True):
        assert t["success"] is True, t
        assert t["faulted"] is False
        assert t["start_s"] == pytest.approx(5.0 * tr.number)
        assert t["duration_s"] == pytest.approx(tr.T)
        assert t["last_second_max_error_rad"] < 0.05
        assert t["peak_abs_u"] <= command_limit(tr) + 1e-9
    assert summary["showcase_transition"] == CAT.showcase().number == 11
    assert summary["tour_duration_s"] == pytest.approx(N_STEPS * DT)
    text = (out_dir / "summary.txt").read_text()
    assert "12/12 transitions succeeded" in text
    assert text.startswith("65 s tour")


def test_experiment_csv_has_the_documented_header_and_65000_rows(experiment):
    header, data = experiment
    assert header == EXPERIMENT_HEADER
    assert data.shape == (N_STEPS, len(COL))
    np.testing.assert_allclose(data[:, COL["t"]], np.arange(N_STEPS) * DT, rtol=1e-9, atol=1e-12)
    modes = data[:, COL["mode"]]
    assert set(np.unique(modes)) == {MODES.index("hold"), MODES.index("transition")}


def test_modes_json_keeps_the_old_indices_and_appends_the_safe_stop(run):
    """modes.json names experiment.csv's mode column; the safe-stop modes (brake, stopped) are
    appended, so 0, 1, 2 keep their meaning in older run folders."""
    names = json.loads((run[3] / "modes.json").read_text())["mode"]
    assert names == list(MODES)
    assert names == ["hold", "transition", "fault", "brake", "stopped"]


def test_experiment_csv_follows_the_schedule(experiment):
    _, data = experiment
    active = data[:, COL["transition"]].astype(int)
    mode = data[:, COL["mode"]].astype(int)
    expected = np.zeros(N_STEPS, dtype=int)
    for tr in CAT:
        a = round(5.0 * tr.number / DT)
        expected[a : a + round(tr.T / DT)] = tr.number
    np.testing.assert_array_equal(active, expected)
    np.testing.assert_array_equal(mode == MODES.index("transition"), expected > 0)


def test_experiment_csv_physics(run, experiment):
    _, data = experiment
    true = data[:, [COL[f"{n}_true"] for n in NAMES]]
    ref = data[:, [COL[f"{n}_ref"] for n in NAMES]]
    meas = data[:, [COL[f"{n}_meas"] for n in ("theta", "alpha", "beta")]]
    # Ideal profile: the encoders report the true angles (no quantisation, no noise).
    np.testing.assert_allclose(meas, true[:, :3], rtol=1e-9, atol=1e-9)
    # ... and the arm does what it is told: u_actual is the previous command (no lag, no delay).
    u, u_act = data[:, COL["u"]], data[:, COL["u_actual"]]
    np.testing.assert_allclose(u_act[1:], u[:-1], rtol=1e-9, atol=1e-9)
    # theta_ddot = u: the arm rate is the running sum of the applied commands.
    th_dot = true[:, 3]
    np.testing.assert_allclose(np.diff(th_dot), u[:-1] * DT, rtol=0, atol=1e-7)
    # The tour ends back at EP0 (hanging), at rest.
    ep0 = CAT.transitions[0].start.state
    assert np.abs(wrap_angle(true[-1000:, 1:3] - ep0[1:3])).max() < 0.01
    assert np.abs(true[-1000:, 0]).max() < 0.05
    assert np.abs(true[-1000:, 3:6]).max() < 0.05
    # During transition 11 the reference is the feedforward file's samples.
    ff = np.loadtxt(run[3] / "transition_11.csv", delimiter=",", skiprows=1)
    a = round(55.0 / DT)
    n = round(CAT.get(11).T / DT)
    np.testing.assert_allclose(ref[a : a + n], ff[:n, 1:8], rtol=1e-8, atol=1e-9)
    # After transition 3 the hold keeps alpha's reference at +2 pi: the winding is kept.
    k3 = round((15.0 + CAT.get(3).T) / DT) + 10
    assert ref[k3, 1] == pytest.approx(2 * np.pi)
    assert true[k3 + 500, 1] == pytest.approx(2 * np.pi, abs=0.05)


def test_gain_files(run):
    out_dir = run[3]
    for tr in CAT:
        path = out_dir / f"transition_{tr.number:02d}_gains.csv"
        assert path.read_text().split("\n", 1)[0] == GAINS_HEADER
        g = np.loadtxt(path, delimiter=",", skiprows=1)
        M = round(tr.T / DT)
        assert g.shape == (M, 8)
        np.testing.assert_allclose(g[:, 0], np.arange(M) * DT, rtol=1e-12, atol=1e-12)
        assert np.all(np.isfinite(g))
        # The hand-over: the last gain is the one-step LQ gain on the terminal weight
        # terminal_scale x the hold's Riccati matrix at the target EP. It is the hold's own gain
        # when the tracking R is terminal_scale x the hold's (the paper's weights, test_lqr.py);
        # the default design's tracking R is 3 x its hold's at scale 1, so its gain steps there.
        hd = HOLDS[tr.end.name]
        Ad, Bd = zoh(hd.A, hd.B, DT)
        P = DESIGN.tracking.terminal_scale * hd.P_d
        K_end = np.linalg.solve(DESIGN.tracking.R * DT + Bd.T @ P @ Bd, Bd.T @ P @ Ad)[0]
        assert np.abs(g[-1, 1:] - K_end).max() < 1e-6 * np.abs(K_end).max()
        meta = json.loads(path.with_suffix(".json").read_text())
        assert meta["transition"] == tr.number
        assert meta["sign_convention"] == "u = u* - K (x - x*)"
        assert meta["state_order"] == list(NAMES)
        assert meta["dt_s"] == DT
        assert meta["spikes"]["max_abs_K_d"] == pytest.approx(np.abs(g[:, 1:]).max(), rel=1e-12)


def test_hold_gains_file(run):
    """holds.json: the hold LQR the controller ran at every equilibrium of the tour."""
    holds = json.loads((run[3] / "holds.json").read_text())["holds"]
    assert [h["name"] for h in holds] == ["EP0", "EP1", "EP2", "EP3"]
    for h in holds:
        assert h["in_schedule"] is True  # the paper's tour holds at every equilibrium
        assert h["dt_s"] == DT
        K = HOLDS[h["name"]].K_d[0]
        np.testing.assert_allclose(h["K_d"], K, rtol=0, atol=1e-12 * np.abs(K).max())


def test_bad_profile_is_a_one_line_error(tmp_path, capsys):
    out_dir = tmp_path / "run"
    rc = main(
        [
            "run",
            "--out",
            str(out_dir),
            "--profile",
            "bench",
            "--no-continuous-gains",
            "--cache",
            str(tmp_path / "cache"),
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("rdip: error: ")
    assert "bench" in lines[0] and "ideal" in lines[0] and "rig" in lines[0]
    assert "Traceback" not in err
    assert not out_dir.exists()
