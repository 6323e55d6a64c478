"""Trajectory files: exact round trip, refusal of anything inconsistent, the solve cache and the
`rdip solve` output folder."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import casadi
import numpy as np
import pytest

import rdip.feedforward.batch
from rdip.cli.main import main
from rdip.core.marker import MARKER, folder_problems, read_marker
from rdip.core.params import Params
from rdip.feedforward.cache import KIND, cache_key
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.files import (
    TrajectoryFileError,
    build_sidecar,
    read_trajectory,
    write_trajectory,
)
from rdip.feedforward.pipeline import SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem

HEADER = "t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,int_theta,u"
SETTINGS = SolverSettings(starts=1, search="full")


@pytest.fixture(scope="module")
def tr11():
    return load_catalogue().get(11)


@pytest.fixture(scope="module")
def result(tr11):
    return solve_transition(TransitionProblem(tr11), SETTINGS)


@pytest.fixture(scope="module")
def written(result, tr11, tmp_path_factory) -> Path:
    """transition_11.csv and its sidecar, written once; tests copy them before damaging."""
    d = tmp_path_factory.mktemp("written")
    key = cache_key(Params(), tr11, SETTINGS.as_dict())
    write_trajectory(d, 11, result.sampled, build_sidecar(result, SETTINGS.as_dict(), key))
    return d / "transition_11.csv"


@pytest.fixture
def copy(written, tmp_path) -> Path:
    for p in (written, written.with_suffix(".json")):
        shutil.copyfile(p, tmp_path / p.name)
    return tmp_path / written.name


# ---- round trip ---------------------------------------------------------------------------------


def test_file_names_and_header(written):
    assert written.name == "transition_11.csv"
    assert written.with_suffix(".json").exists()
    lines = written.read_text().splitlines()
    assert lines[0] == HEADER
    assert all(len(ln.split(",")) == 9 for ln in lines[1:])


def test_round_trip_is_bit_exact(written, result, tr11):
    stored = read_trajectory(written, Params(), tr11)
    s = result.sampled
    assert stored.number == 11
    for name in ("t", "x", "u"):
        assert np.array_equal(getattr(stored.sampled, name), getattr(s, name)), name
    assert stored.sampled.kind == "sampled"
    k = result.trajectory
    assert stored.knots.kind == k.kind == "hermite-simpson"
    for name in ("t", "x", "u", "u_mid", "xdot"):
        assert np.array_equal(getattr(stored.knots, name), getattr(k, name)), name
    assert stored.cost == result.cost


def test_samples_run_from_zero_to_T_at_1_kHz(written, tr11):
    data = np.loadtxt(written, delimiter=",", skiprows=1)
    t = data[:, 0]
    assert t[0] == 0.0
    assert t[-1] == tr11.T == 2.5
    assert data.shape == (2501, 9)
    np.testing.assert_array_equal(t, np.arange(2501) / 1000.0)
    # boundary rows are the boundary states
    np.testing.assert_allclose(data[0, 1:8], tr11.x0, atol=1e-12)
    np.testing.assert_allclose(data[-1, 1:8], tr11.xT, atol=1e-12)


# ---- refusals -----------------------------------------------------------------------------------


def refuses(path: Path, match: str, **kw) -> str:
    with pytest.raises(TrajectoryFileError, match=match) as info:
        read_trajectory(path, **kw)
    msg = str(info.value)
    assert str(path) in msg or path.with_suffix(".json").name in msg, msg
    return msg


def replace_line(path: Path, index: int, new: str) -> None:
    lines = path.read_text().splitlines()
    lines[index] = new
    path.write_text("\n".join(lines) + "\n")


def test_refuses_a_wrong_header(copy):
    replace_line(copy, 0, "t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,u,int_theta")
    msg = refuses(copy, "header must be exactly")
    assert str(copy) in msg and HEADER in msg


def test_refuses_a_missing_sidecar(copy):
    copy.with_suffix(".json").unlink()
    msg = refuses(copy, "sidecar")
    assert str(copy) in msg and "transition_11.json" in msg and "missing" in msg


def test_refuses_other_parameters(copy, tr11):
    other = Params().replace(M1=0.19)
    msg = refuses(copy, "parameters", params=other)
    assert str(copy) in msg
    assert Params().content_hash() in msg and other.content_hash() in msg
    # the right parameters are accepted
    assert read_trajectory(copy, params=Params()).number == 11


def test_refuses_another_transition(copy, tr11):
    cat = load_catalogue()
    for other in (cat.get(12), tr11.with_(T=2.6)):
        msg = refuses(copy, "another transition", transition=other)
        assert str(copy) in msg
    assert read_trajectory(copy, transition=tr11).number == 11


def test_refuses_nan(copy):
    lines = copy.read_text().splitlines()
    fields = lines[1000].split(",")
    fields[2] = "nan"
    replace_line(copy, 1000, ",".join(fields))
    msg = refuses(copy, "NaN")
    assert str(copy) in msg


@pytest.mark.parametrize("how", ["swap", "repeat"])
def test_refuses_non_increasing_time(copy, how):
    lines = copy.read_text().splitlines()
    if how == "swap":
        lines[500], lines[501] = lines[501], lines[500]
    else:
        lines[501] = lines[500]
    copy.write_text("\n".join(lines) + "\n")
    msg = refuses(copy, "increase")
    assert str(copy) in msg


def test_refuses_a_missing_file(tmp_path):
    refuses(tmp_path / "transition_03.csv", "no such trajectory file")


# ---- the cache and the output folder ------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """`rdip solve --transition 11 --search full` twice into two folders with one cache. The second run must
    not solve: `rdip.feedforward.batch.solve_transition` is replaced by a function that fails the test."""
    root = tmp_path_factory.mktemp("cli")
    cache, d1, d2 = root / "cache", root / "D1", root / "D2"
    mp = pytest.MonkeyPatch()
    mp.setenv("MPLBACKEND", "Agg")
    runs = []
    try:
        for i, out in enumerate((d1, d2)):
            if i == 1:

                def no_solve(*_a, **_k):
                    raise AssertionError("the second run solved instead of using the cache")

                mp.setattr(rdip.feedforward.batch, "solve_transition", no_solve)
            argv = ["solve", "--transition", "11", "--out", str(out), "--cache", str(cache)]
            argv += ["--search", "full"]  # the first run searches, the second takes the cache
            cap = _Capture()
            with cap:
                rc = main([*argv, "--workers", "1"])
            runs.append((rc, cap.out, cap.err))
    finally:
        mp.undo()
    return root, runs


class _Capture:
    """Capture stdout/stderr of an in-process CLI run inside a module-scoped fixture."""

    def __enter__(self):
        self._out, self._err = io.StringIO(), io.StringIO()
        self._stack = contextlib.ExitStack()
        self._stack.enter_context(contextlib.redirect_stdout(self._out))
        self._stack.enter_context(contextlib.redirect_stderr(self._err))
        return self

    def __exit__(self, *exc):
        self._stack.close()
        self.out, self.err = self._out.getvalue(), self._err.getvalue()
        return False


def test_second_run_comes_from_the_cache(cli_runs):
    root, ((rc1, out1, err1), (rc2, out2, err2)) = cli_runs
    assert rc1 == 0 and rc2 == 0, (err1, err2)
    assert ": from cache" not in err1 and "(0 from cache)" in err1
    assert "transition 11: EP0 -> EP3: from cache" in err2 and "(1 from cache)" in err2
    assert "cached" in out2 and "cached" not in out1
    a, b = root / "D1" / "transition_11.csv", root / "D2" / "transition_11.csv"
    assert a.read_bytes() == b.read_bytes()
    # the cache holds exactly the one entry, complete, with its checksum manifest
    entries = list((root / "cache").iterdir())
    assert len(entries) == 1
    assert sorted(p.name for p in entries[0].iterdir()) == [
        MARKER,
        "transition_11.csv",
        "transition_11.json",
    ]
    assert (entries[0] / "transition_11.csv").read_bytes() == a.read_bytes()
    marker = read_marker(entries[0])
    assert marker["kind"] == KIND and marker["key"] == entries[0].name
    assert folder_problems(entries[0], KIND) == []
    assert sorted(marker["files"]) == ["transition_11.csv", "transition_11.json"]


def test_the_output_folder(cli_runs):
    root, _ = cli_runs
    for d in (root / "D1", root / "D2"):
        assert sorted(p.name for p in d.iterdir()) == sorted(
            [
                ".rdip-output.json",
                "transition_11.csv",
                "transition_11.json",
                "solve_summary.txt",
                "figure8_states.png",
                "figure9_inputs.png",
            ]
        )
        for png in ("figure8_states.png", "figure9_inputs.png"):
            data = (d / png).read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
        summary = (d / "solve_summary.txt").read_text()
        assert "EP0 -> EP3" in summary and "verified" in summary
    # no staging folders left next to the outputs
    assert not [p for p in root.iterdir() if p.name.endswith(".partial")]


def test_the_sidecar_records_the_provenance(cli_runs, tr11):
    root, _ = cli_runs
    meta = json.loads((root / "D1" / "transition_11.json").read_text())
    p = Params()
    assert meta["params"]["hash"] == p.content_hash()
    assert meta["params"]["values"] == p.as_dict()
    assert meta["transition"]["number"] == 11 and meta["transition"]["T"] == 2.5
    assert meta["transition"]["start"] == "EP0" and meta["transition"]["end"] == "EP3"
    assert meta["transcription"] == "hermite-simpson"
    assert isinstance(meta["n_segments"], int) and meta["n_segments"] >= 50
    assert len(meta["knots"]["t"]) == meta["n_segments"] + 1
    solver = meta["solver"]
    assert solver["name"] == "ipopt"
    assert casadi.__version__ in solver["via"]
    assert solver["status"] == "Solve_Succeeded"
    # A real IPOPT run: even the warm-started refinement takes a few iterations (measured 4).
    assert isinstance(solver["iterations"], int) and solver["iterations"] >= 1
    assert solver["solve_time_s"] > 0
    assert meta["pipeline_wall_time_s"] >= solver["solve_time_s"]
    assert 100 < meta["cost"] < 10_000
    v = meta["verification"]
    assert v["passed"] is True and v["reasons"] == []
    assert v["bc_error"] <= 1e-8
    assert 0 < v["dynamics_error_angles_rad"] <= 5e-5
    assert 0 < v["window_error_rad"] <= 1e-4
    assert set(v["limit_use_percent"]) >= {"theta", "theta_dot", "u"}
    assert all(0 < u <= 100 for u in v["limit_use_percent"].values())
    assert meta["kept"].startswith("kept ")
    assert meta["attempts"] and all("status" in a for a in meta["attempts"])
    # the sidecar's knots rebuild the file's trajectory: sampling them gives the CSV
    stored = read_trajectory(root / "D1" / "transition_11.csv", p, tr11)
    resampled = stored.knots.sample(meta["sample_rate_hz"], p)
    np.testing.assert_array_equal(resampled.t, stored.sampled.t)
    np.testing.assert_allclose(resampled.x, stored.sampled.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(resampled.u, stored.sampled.u, rtol=0, atol=1e-12)
