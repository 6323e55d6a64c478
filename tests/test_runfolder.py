"""The run-folder format (rdip.experiment.records): a real short run written and read back.

What the runner held in memory (the `RunResult`) must come back from the folder: the 1 kHz log
to the written precision, the gains exactly, the hold gains the controller ran, the summary;
and the exporter's tables (rdip.export.tables) must be those same numbers."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from rdip.core.equilibria import equilibria
from rdip.core.marker import MARKER, folder_problems, read_marker
from rdip.experiment.flight.loop import MODES
from rdip.experiment.records import gains as rg
from rdip.experiment.records import layout as rf
from rdip.experiment.records import log as rlog
from rdip.experiment.records import montecarlo as rmc
from rdip.experiment.records.run import open_run
from rdip.experiment.studies.montecarlo import MonteCarloStudy, TrialResult, write_montecarlo
from rdip.export.tables import load_run_folder
from rdip.feedback.hold import Q_HOLD, R_HOLD, hold_gains
from rdip.feedforward.catalogue import load_catalogue
from rdip.rig.plant import get_profile
from support import string_constants


@pytest.fixture(scope="module")
def run(two_transition):
    return two_transition()


def _written(a: np.ndarray) -> np.ndarray:
    """`a` as experiment.csv writes it (EXPERIMENT_FMT), parsed back."""
    return np.char.mod(rlog.EXPERIMENT_FMT, np.asarray(a, dtype=float)).astype(float)


def test_the_folder_holds_exactly_the_layout(run):
    _, run_dir = run
    expected = {
        rf.DESIGN,
        rf.PARAMS,
        rf.PLANT_PARAMS,
        rf.EXPERIMENT,
        rf.MODES_JSON,
        rf.SUMMARY,
        rf.SUMMARY_TEXT,
        rf.HOLDS,
        rf.FIGURE_GAINS,
        rf.FIGURE_TOUR,
        rf.REPORT,
        MARKER,
    }
    for n in (11, 12):
        expected |= {
            rf.trajectory_name(n),
            rf.trajectory_sidecar_name(n),
            rf.gains_name(n),
            rf.gains_sidecar_name(n),
        }
    assert {p.name for p in run_dir.iterdir()} == expected  # no continuous gains: not computed
    assert rf.trajectory_name(11) == "transition_11.csv"
    assert rf.gains_continuous_name(3) == "transition_03_gains_continuous.csv"
    with open(run_dir / rf.EXPERIMENT) as fh:
        assert fh.readline().rstrip("\n") == rlog.EXPERIMENT_HEADER
    modes = json.loads((run_dir / rf.MODES_JSON).read_text())
    assert modes == {"mode": list(MODES)}  # the mode column's values, by index
    assert modes["mode"][:3] == ["hold", "transition", "fault"]


def test_experiment_log_round_trip(run):
    res, run_dir = run
    log = rlog.read_experiment_log(run_dir)
    mem = res.log
    assert log.t.shape == mem.t.shape == (res.schedule.n_steps,)
    for name in ("t", "y", "x_true", "x_est", "x_ref", "u", "u_actual"):
        got, want = getattr(log, name), getattr(mem, name)
        assert got.shape == want.shape, name
        np.testing.assert_array_equal(got, _written(want), err_msg=name)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(log.mode, mem.mode)
    np.testing.assert_array_equal(log.transition, mem.transition)
    assert log.mode.dtype == mem.mode.dtype and log.transition.dtype == mem.transition.dtype
    assert log.fault_reason == mem.fault_reason
    cols = rlog.read_experiment_columns(run_dir, ("transition", "alpha_true"))
    np.testing.assert_array_equal(cols["alpha_true"], log.x_true[:, 1])
    with pytest.raises(rf.RunFolderError, match="missing column"):
        rlog.read_experiment_columns(run_dir, ("no_such_column",))


def test_gains_round_trip_exactly(run):
    res, run_dir = run
    for number, d in res.tracking.items():
        g = rg.read_gains(run_dir, number)
        np.testing.assert_array_equal(g.t, d.t[:-1])
        np.testing.assert_array_equal(g.K, d.K_d)
        assert g.K_c is None and g.t_c is None
        assert g.meta["transition"] == number
        assert g.meta["sign_convention"] == rg.SIGN_CONVENTION
        assert g.meta["dt_s"] == d.dt
        assert g.meta["spikes"] == json.loads(json.dumps(d.spikes()))


def test_continuous_gains_round_trip(run, tmp_path):
    """With the continuous gains computed, they are written and read back exactly."""
    from rdip.experiment.tour.run import write_run

    res, _ = run
    rng = np.random.default_rng(0)
    designs = {
        n: dataclasses.replace(d, K_c=rng.normal(size=(d.t.size, 7)), P_c_max_eig=d.P_d_max_eig)
        for n, d in res.tracking.items()
    }
    out = tmp_path / "run"
    write_run(out, dataclasses.replace(res, tracking=designs))
    for n, d in designs.items():
        g = rg.read_gains(out, n)
        np.testing.assert_array_equal(g.t_c, d.t)
        np.testing.assert_array_equal(g.K_c, d.K_c)
        assert (out / rf.gains_continuous_name(n)).is_file()


def test_stored_hold_gains_are_the_ones_the_controller_ran(run):
    res, run_dir = run
    holds = rg.read_holds(run_dir, res.params)
    assert [h.name for h in holds] == [ep.name for ep in equilibria(2)]
    ran = {ph.equilibrium.name: ph.K[0] for ph in res.schedule.phases if ph.kind == "hold"}
    assert {h.name for h in holds if h.in_schedule} == set(ran) == {"EP0", "EP3"}
    for h, ep in zip(holds, equilibria(2), strict=True):
        d = hold_gains(ep, res.params)
        scale = np.abs(d.K_d).max()
        assert np.abs(h.K_d - d.K_d[0]).max() <= 1e-12 * scale, h.name
        assert np.abs(h.K_c - d.K_c[0]).max() <= 1e-12 * np.abs(d.K_c).max(), h.name
        if h.name in ran:
            np.testing.assert_array_equal(h.K_d, ran[h.name])
        np.testing.assert_array_equal(h.Q, Q_HOLD)
        np.testing.assert_array_equal(h.R, R_HOLD)
        np.testing.assert_array_equal(h.x_ep, ep.state)
        assert h.label == ep.label and h.index == ep.index
        assert h.dt == res.schedule.dt == d.dt
    with pytest.raises(rf.RunFolderError, match="designed for parameters"):
        rg.read_holds(run_dir, res.params.replace(M1=0.2))


def test_summary_round_trip(run):
    res, run_dir = run
    rec = open_run(run_dir)
    cat = load_catalogue()
    assert rec.order == [11, 12] == [m["number"] for m in res.metrics]
    assert rec.showcase_transition == res.showcase == cat.showcase().number == 11
    assert rec.summary["showcase_transition"] == 11
    assert rec.tour_duration_s == res.schedule.n_steps * res.schedule.dt == 15.0
    assert rec.n_succeeded == res.n_succeeded
    assert rec.summary["success"] is res.success
    assert rec.summary["transitions"] == json.loads(json.dumps(res.metrics))
    assert rec.summary["seed"] == res.seed and rec.summary["plant"] == res.plant_kind
    assert rec.params == res.params
    assert rec.plant_params.content_hash() == res.plant_params.content_hash()
    assert rec.summary["plant_params_hash"] == res.plant_params.content_hash()
    text = (run_dir / rf.SUMMARY_TEXT).read_text()
    assert text.startswith("15 s tour") and "2/2 transitions succeeded" in text


def test_older_summary_without_the_new_keys(run, tmp_path):
    """A folder of an older rdip (no marker, a summary without the newer keys): read with one
    warning line; the showcase follows the catalogue's rule on the sidecars and the tour length
    the 5 s cycles."""
    _, run_dir = run
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    (old / MARKER).unlink()
    summary = json.loads((old / rf.SUMMARY).read_text())
    del summary["showcase_transition"], summary["tour_duration_s"]
    summary["transitions"] = summary["transitions"][::-1]  # 12 first: the rule must pick 11
    for i, m in enumerate(summary["transitions"]):  # older runs flew 5 s cycles
        m["start_s"] = 5.0 * (i + 1)
    (old / rf.SUMMARY).write_text(json.dumps(summary))
    warnings = []
    rec = open_run(old, warnings.append)
    assert rec.showcase_transition == 11
    assert rec.order == [12, 11]
    assert rec.tour_duration_s == 15.0 and rec.manifest is None
    assert len(warnings) == 1 and "no checksum manifest" in warnings[0] and str(old) in warnings[0]
    # the consistency checks still run on what is read
    assert rec.trajectory(12).number == 12


def test_exporter_tables_equal_what_the_runner_held(run):
    res, run_dir = run
    tables = load_run_folder(run_dir)
    assert tables.dt == res.schedule.dt
    stored = {it.stored.number: it.stored for it in res.items}
    phases = [ph for ph in res.schedule.phases if ph.kind == "transition"]
    assert tables.order == [ph.transition for ph in phases]
    for tr, ph in zip(tables.transitions, phases, strict=True):
        d = res.tracking[tr.number]
        n = d.K_d.shape[0]
        assert tr.n_steps == n == ph.n
        assert tr.start_s == ph.start * res.schedule.dt
        np.testing.assert_array_equal(tr.K, d.K_d)
        np.testing.assert_array_equal(tr.K, ph.K)
        np.testing.assert_array_equal(tr.t, d.t[:-1])
        s = stored[tr.number].sampled
        np.testing.assert_array_equal(tr.x_ref, s.x[:n])
        np.testing.assert_array_equal(tr.u_ref, s.u[:n])
        # the schedule's reference comes from the knot interpolant: the same to round-off
        np.testing.assert_allclose(tr.x_ref, ph.x_ref[:n], rtol=0, atol=1e-9)
    ran = {ph.equilibrium.name: ph.K[0] for ph in res.schedule.phases if ph.kind == "hold"}
    for name, K in ran.items():
        np.testing.assert_array_equal(tables.hold(name).K_d, K)
    for h in tables.holds:
        np.testing.assert_array_equal(h.K_c, res.holds[h.name].K_c[0])
    assert [(p.kind, p.n_steps) for p in tables.phases] == [
        (ph.kind, ph.n) for ph in res.schedule.phases
    ]
    man = tables.manifest()
    assert man["hold_Q_diag"] == np.diag(Q_HOLD).tolist()
    assert man["hold_R"] == R_HOLD.ravel().tolist()


def _study(res) -> tuple[MonteCarloStudy, list[TrialResult]]:
    numbers = [m["number"] for m in res.metrics]
    results = [
        TrialResult(5.0, i, np.array([True, i % 2 == 0]), None, np.zeros(2)) for i in range(2)
    ]
    rates = np.array([[1.0, 0.5]])
    return MonteCarloStudy(2, [5.0], numbers, rates, np.array([0.5]), 0), results


def test_montecarlo_into_its_own_folder_and_into_the_run_folder(run, tmp_path):
    res, run_dir = run
    study, results = _study(res)
    own = tmp_path / "mc"
    written = write_montecarlo(own, study, results, res.params, get_profile("rig"))
    assert sorted(written) == sorted(rmc.FILES)
    assert sorted(p.name for p in own.iterdir()) == sorted([*rmc.FILES, MARKER])
    assert folder_problems(own, rmc.KIND) == []
    doc = rmc.read_montecarlo(own)
    assert doc["success_rate"] == [[1.0, 0.5]] and doc["transitions"] == [11, 12]
    assert doc["params_hash"] == res.params.content_hash()
    assert (own / rmc.TRIALS).read_text().splitlines()[0] == "level,trial,fault,ok_11,ok_12"

    # into a copy of the run folder: the run's files stay, the report shows the study
    folder = tmp_path / "run"
    shutil.copytree(run_dir, folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.name not in (rf.REPORT, MARKER)}
    assert 'id="robustness-absent"' in (folder / rf.REPORT).read_text()
    written = write_montecarlo(folder, study, results, res.params, get_profile("rig"))
    assert rf.REPORT in written
    after = {p.name: p.read_bytes() for p in folder.iterdir()}
    assert all(after[k] == v for k, v in before.items())
    assert set(after) == set(before) | set(rmc.FILES) | {rf.REPORT, MARKER}
    # the run folder's manifest now vouches for the study's files too
    assert folder_problems(folder, rf.KIND) == []
    assert set(rmc.FILES) <= set(read_marker(folder)["files"])
    page = (folder / rf.REPORT).read_text()
    assert 'id="montecarlo"' in page and "robustness-absent" not in page

    with pytest.raises(rf.RunFolderError, match="folder of its own"):
        write_montecarlo(folder, study, results, res.params.replace(M1=0.2), get_profile("rig"))


# Every file name of a run folder, its studies' included: only rdip.experiment.records spells
# them (a full name; the per-transition gain files by their numbered suffix).
_NAMES = re.compile(
    r"(?<![\w.])(params\.toml|plant_params\.toml|design\.toml|experiment\.csv|modes\.json|"
    r"summary\.json|summary\.txt|holds\.json|figure10_gains\.png|figure11_tour\.png|"
    r"report\.html|montecarlo\.json|montecarlo\.txt|trials\.csv|figure_montecarlo\.png|"
    r"robustness\.(json|csv|txt)|figure_robustness\w*\.png|link_timing\.json|"
    r"figure_link_latency\.png)|(\d|\})_gains(_continuous)?\.(csv|json)"
)


def test_no_reader_or_writer_spells_a_run_folder_file_name():
    """Outside rdip.experiment.records, the package uses its names (docstrings aside)."""
    import rdip

    src = Path(rdip.__file__).parent
    modules = [p for p in sorted(src.rglob("*.py")) if "records" not in p.relative_to(src).parts]
    assert len(modules) > 100
    for path in modules:
        for line, text in string_constants(path):
            hit = _NAMES.search(text)
            assert hit is None, f"{path.relative_to(src)}:{line} spells {hit[0]!r}: {text!r}"
