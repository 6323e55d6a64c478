"""The run-folder loader behind `rdip export` (rdip.export.tables), and the small run folder
the export and report tests share (two transitions, EP0 -> EP3 -> EP0, flown on the rig)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from rdip.core.marker import MARKER, write_marker
from rdip.core.model import NX, linearize
from rdip.core.params import Params
from rdip.experiment.records.layout import KIND
from rdip.export.tables import RunFolderError, load_run_folder
from rdip.feedback.discretize import zoh


@pytest.fixture(scope="module")
def run_dir(two_transition) -> Path:
    return two_transition()[1]


def _rows(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_tables_are_the_run_folder_rows_at_the_control_rate(run_dir):
    tables = load_run_folder(run_dir)
    assert tables.order == [11, 12]
    assert tables.params_hash == Params.from_toml(run_dir / "params.toml").content_hash()
    for tr in tables.transitions:
        traj = _rows(run_dir / f"transition_{tr.number:02d}.csv")
        gains = _rows(run_dir / f"transition_{tr.number:02d}_gains.csv")
        n = int(round(tr.T / tables.dt))
        assert tr.n_steps == n == gains.shape[0] == traj.shape[0] - 1
        np.testing.assert_array_equal(tr.t, gains[:, 0])
        np.testing.assert_allclose(tr.t, np.arange(n) * tables.dt, atol=1e-12)
        np.testing.assert_array_equal(tr.x_ref, traj[:n, 1:8])
        np.testing.assert_array_equal(tr.u_ref, traj[:n, 8])
        np.testing.assert_array_equal(tr.K, gains[:, 1:])
        # the last CSV row is the catalogue's end state (up to the boundary tolerance)
        np.testing.assert_allclose(traj[n, 1:8], tr.x_end, atol=1e-6)


def test_hold_gains_are_stabilising_and_continue_the_tvlqr_gains(run_dir):
    """The hold gains the run stored close a stable 1 kHz loop at their
    equilibrium, and each transition's last TVLQR gain (Riccati recursion started from the
    target's hold Riccati matrix) equals the target's hold gain: the hand-over is seamless."""
    tables = load_run_folder(run_dir)
    params = tables.params
    for h in tables.holds:
        A, B = linearize(h.x_ep[:NX], 0.0, params)
        Ad, Bd = zoh(A, B, tables.dt)
        assert np.abs(np.linalg.eigvals(Ad - Bd @ h.K_d[None, :])).max() < 1.0
        assert np.linalg.eigvals(A - B @ h.K_c[None, :]).real.max() < 0.0
    for tr in tables.transitions:
        K_hold = tables.hold(tr.end).K_d
        assert np.abs(tr.K[-1] - K_hold).max() < 1e-5 * np.abs(K_hold).max()


def test_phases_tile_the_tour(run_dir):
    tables = load_run_folder(run_dir)
    kinds = [p.kind for p in tables.phases]
    assert kinds == ["hold", "transition", "hold", "transition", "hold"]
    t = 0
    for p in tables.phases:
        assert p.start_s == pytest.approx(t * tables.dt)
        t += p.n_steps
    assert t * tables.dt == pytest.approx(15.0)  # hold to 5 s, 2 cycles of 5 s
    hold_ep3 = tables.phases[2]
    assert hold_ep3.ep == "EP3" and hold_ep3.theta_max == tables.transition(12).limits["theta_max"]
    np.testing.assert_array_equal(hold_ep3.x_ref, tables.transition(11).x_end)


def test_refuses_inconsistent_folders(run_dir, tmp_path):
    """Each gap is refused naming the file: first by the checksum manifest; once the folder is
    re-signed (the marker rewritten over the changed files), by the consistency checks."""
    bad = tmp_path / "run"
    shutil.copytree(run_dir, bad)
    (bad / "transition_12_gains.csv").unlink()
    with pytest.raises(RunFolderError, match=r"transition_12_gains\.csv: missing"):
        load_run_folder(bad)

    shutil.copy(run_dir / "transition_12_gains.csv", bad)
    lines = (bad / "transition_12_gains.csv").read_text().splitlines()
    (bad / "transition_12_gains.csv").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(RunFolderError, match=r"transition_12_gains\.csv: changed since"):
        load_run_folder(bad)
    write_marker(bad, KIND)
    with pytest.raises(RunFolderError, match=r"transition_12_gains\.csv: .*do not match"):
        load_run_folder(bad)

    shutil.copy(run_dir / "transition_12_gains.csv", bad)
    Params().replace(M1=0.2).to_toml(bad / "params.toml")
    with pytest.raises(RunFolderError, match=r"params\.toml: changed since"):
        load_run_folder(bad)
    write_marker(bad, KIND)
    with pytest.raises(RunFolderError, match="parameters"):
        load_run_folder(bad)

    with pytest.raises(RunFolderError, match="no such run folder"):
        load_run_folder(tmp_path / "nothing")


def test_refuses_a_folder_without_stored_hold_gains(run_dir, tmp_path):
    """An older rdip did not store the hold gains: the exporter says so instead of recomputing."""
    from rdip.experiment.records.layout import HOLDS

    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    (old / HOLDS).unlink()
    (old / MARKER).unlink()  # an older rdip wrote no marker either
    with pytest.raises(RunFolderError, match=r"holds\.json: missing.*older rdip.*again"):
        load_run_folder(old, lambda _m: None)
