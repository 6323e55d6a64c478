"""`rdip export`: the mat, npz, csv and C outputs hold the run folder's tables exactly (C: to
float precision, checked by compiling a program against the generated files)."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from rdip.core.errors import RdipError
from rdip.export import export_run, load_run_folder


@pytest.fixture(scope="module")
def run_dir(two_transition) -> Path:
    return two_transition()[1]


@pytest.fixture(scope="module")
def tables(run_dir):
    return load_run_folder(run_dir)


def _no_leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if p.name.startswith(".")]


# ---- mat ----------------------------------------------------------------------------------------


def test_mat_layout_and_values(run_dir, tables, tmp_path):
    out = tmp_path / "rdip.mat"
    export_run(run_dir, "mat", out)
    S = loadmat(out)  # MATLAB's view: every struct is 1x1, vectors keep their orientation
    r = S["rdip"][0, 0]
    assert str(r["params_hash"][0]) == tables.params_hash
    assert "u = u_ref - K*(x - x_ref)" in str(r["sign_convention"][0])
    assert [str(c[0]) for c in r["state_names"][:, 0]] == [
        "theta",
        "alpha",
        "beta",
        "theta_dot",
        "alpha_dot",
        "beta_dot",
        "int_theta",
    ]
    assert r["order"].shape == (2, 1) and r["order"][:, 0].tolist() == [11, 12]
    np.testing.assert_array_equal(r["start_s"][:, 0], [5.0, 10.0])
    ep3 = r["hold"][0, 0]["EP3"][0, 0]
    assert ep3["K"].shape == (1, 7)
    np.testing.assert_array_equal(ep3["K"][0], tables.hold("EP3").K_d)
    sched = r["schedule"][0, 0]
    assert [str(c[0]) for c in sched["kind"][:, 0]] == [p.kind for p in tables.phases]
    assert sched["x_ref"].shape == (len(tables.phases), 7)
    for tr in tables.transitions:
        m = S[f"tr{tr.number:02d}"][0, 0]
        n = tr.n_steps
        assert m["time"].shape == (n, 1) and m["u_ref"].shape == (n, 1)  # columns
        assert m["x_ref"].shape == (n, 7) and m["K"].shape == (n, 7)
        np.testing.assert_array_equal(m["time"][:, 0], tr.t)
        np.testing.assert_array_equal(m["x_ref"], tr.x_ref)
        np.testing.assert_array_equal(m["u_ref"][:, 0], tr.u_ref)
        np.testing.assert_array_equal(m["K"], tr.K)
        np.testing.assert_array_equal(m["x_end"][0], tr.x_end)
        np.testing.assert_array_equal(m["K_hold_end"][0], tables.hold(tr.end).K_d)
        assert float(m["u_max"][0, 0]) == tr.limits["u_max"]
        assert str(m["to"][0]) == tr.end


# ---- npz ----------------------------------------------------------------------------------------


def test_npz_round_trip_without_pickle(run_dir, tables, tmp_path):
    out = tmp_path / "rdip.npz"
    export_run(run_dir, "npz", out)
    with np.load(out, allow_pickle=False) as z:
        meta = json.loads(str(z["manifest_json"]))
        assert meta["params_hash"] == tables.params_hash
        assert meta["sign_convention"] == "u = u* - K (x - x*)"
        assert z["order"].tolist() == [11, 12]
        np.testing.assert_array_equal(z["hold_K"], [h.K_d for h in tables.holds])
        for tr in tables.transitions:
            p = f"t{tr.number:02d}_"
            np.testing.assert_array_equal(z[p + "x_ref"], tr.x_ref)
            np.testing.assert_array_equal(z[p + "K"], tr.K)
            np.testing.assert_array_equal(z[p + "u_ref"], tr.u_ref)
        assert z["phase_kind"].tolist() == [p.kind for p in tables.phases]


# ---- csv ----------------------------------------------------------------------------------------


def test_csv_folder_is_exact(run_dir, tables, tmp_path):
    out = tmp_path / "csv"
    export_run(run_dir, "csv", out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["params_hash"] == tables.params_hash and manifest["order"] == [11, 12]
    for tr in tables.transitions:
        path = out / f"transition_{tr.number:02d}.csv"
        assert path.read_text().splitlines()[0].startswith("k,t,theta,alpha,beta,")
        d = np.loadtxt(path, delimiter=",", skiprows=1)
        np.testing.assert_array_equal(d[:, 0], np.arange(tr.n_steps))
        np.testing.assert_array_equal(d[:, 2:9], tr.x_ref)
        np.testing.assert_array_equal(d[:, 9], tr.u_ref)
        np.testing.assert_array_equal(d[:, 10:], tr.K)
    hold = np.genfromtxt(out / "hold_gains.csv", delimiter=",", names=True, dtype=None)
    np.testing.assert_array_equal(
        [[row[f"K{i}"] for i in range(1, 8)] for row in hold], [h.K_d for h in tables.holds]
    )
    sched = (out / "schedule.csv").read_text().splitlines()
    assert len(sched) == 1 + len(tables.phases)


# ---- C ------------------------------------------------------------------------------------------

_LOOP_C = (Path(__file__).parents[1] / "docs" / "reference" / "deployment.md").read_text()
_LOOP_C = _LOOP_C[_LOOP_C.index("static void rdip_phase") :]
_LOOP_C = _LOOP_C[: _LOOP_C.index("```")]  # the loop of docs/reference/deployment.md, as documented

_MAIN_C = (
    r"""
#include <stdio.h>
#include "rdip_tables.h"
"""
    + _LOOP_C
    + r"""

int main(void)
{
    int i, j, k, tr, ep, n;
    float x[RDIP_NX], K[RDIP_NX], u, s, d, th, thd, um, xe[RDIP_NX];
    printf("hash %s\n", RDIP_PARAMS_HASH);
    for (i = 0; i < RDIP_N_TRANSITIONS; ++i) {
        rdip_schedule(i, &tr, &s, &d);
        n = rdip_n_steps(tr);
        rdip_limits(tr, &th, &thd, &um);
        rdip_end_state(tr, xe, &ep);
        printf("schedule %d %d %.9g %.9g %d %.9g %.9g %.9g %d", i, tr, s, d, n, th, thd, um, ep);
        for (j = 0; j < RDIP_NX; ++j) printf(" %.9g", xe[j]);
        printf("\n");
        for (k = 0; k < n; ++k) {
            if (rdip_lookup(tr, k, x, &u, K) != RDIP_OK) return 1;
            printf("row %d %d", tr, k);
            for (j = 0; j < RDIP_NX; ++j) printf(" %.9g", x[j]);
            printf(" %.9g", u);
            for (j = 0; j < RDIP_NX; ++j) printf(" %.9g", K[j]);
            printf("\n");
        }
        /* the law, with a pendulum error of 2 pi + 0.1 rad that must wrap to 0.1 */
        rdip_lookup(tr, n / 2, x, &u, K);
        for (j = 0; j < RDIP_NX; ++j) xe[j] = x[j] + 0.01f * (float)(j + 1);
        xe[1] = x[1] + 6.28318530717959f + 0.1f;
        printf("control %d %.9g %.9g\n", tr, rdip_control(x, u, K, xe, 1e9f),
               rdip_control(x, u, K, xe, 1.0f));
    }
    for (ep = 0; ep < RDIP_N_EQUILIBRIA; ++ep) {
        rdip_hold_gain(ep, x, K);
        printf("hold %d", ep);
        for (j = 0; j < RDIP_NX; ++j) printf(" %.9g", K[j]);
        printf("\n");
    }
    for (k = 0; k < N_TOUR; ++k) {  /* the loop's tables at every step of the tour */
        float z[RDIP_NX] = {0};
        rdip_phase(k, x, &u, K, &s);
        printf("step %d %.9g %.9g %.9g %.9g\n", k, x[1], u, K[1], rdip_control(x, u, K, z, s));
    }
    printf("errors %d %d %d %d\n", rdip_n_steps(99), rdip_lookup(99, 0, x, &u, K),
           rdip_lookup(tr, -1, x, &u, K), rdip_lookup(tr, rdip_n_steps(tr), x, &u, K));
    return 0;
}
"""
)


def test_c_tables_compile_and_match_the_csv(run_dir, tables, tmp_path):
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (cc) on this machine")
    out = tmp_path / "c"
    export_run(run_dir, "c", out)
    export_run(run_dir, "csv", tmp_path / "csv")
    n_tour = sum(p.n_steps for p in tables.phases)
    (tmp_path / "main.c").write_text(f"#define N_TOUR {n_tour}\n" + _MAIN_C)
    exe = tmp_path / "check"
    flags = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", f"-I{out}", "-o", str(exe)]
    subprocess.run(
        [cc, *flags, str(tmp_path / "main.c"), str(out / "rdip_tables.c")],
        check=True,
        capture_output=True,
    )
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    rows: dict[int, list] = {}
    sched, control, hold, steps = [], {}, {}, []
    for line in lines.splitlines():
        f = line.split()
        if f[0] == "hash":
            assert f[1] == tables.params_hash
        elif f[0] == "row":
            rows.setdefault(int(f[1]), []).append([float(v) for v in f[3:]])
        elif f[0] == "schedule":
            sched.append(f[1:])
        elif f[0] == "control":
            control[int(f[1])] = (float(f[2]), float(f[3]))
        elif f[0] == "hold":
            hold[int(f[1])] = np.array([float(v) for v in f[2:]], dtype=np.float32)
        elif f[0] == "step":
            steps.append([float(v) for v in f[2:]])
        elif f[0] == "errors":
            assert [int(v) for v in f[1:]] == [-1, -1, -2, -2]
    f32 = np.float32
    for i, tr in enumerate(tables.transitions):
        csv = np.loadtxt(
            tmp_path / "csv" / f"transition_{tr.number:02d}.csv", delimiter=",", skiprows=1
        )
        printed = np.array(rows[tr.number], dtype=np.float32)
        assert printed.shape == (tr.n_steps, 15)
        # every value equals the CSV's double rounded to float, bit for bit
        np.testing.assert_array_equal(printed, csv[:, 2:].astype(f32))
        s = sched[i]
        assert int(s[1]) == tr.number and int(s[4]) == tr.n_steps
        assert f32(float(s[2])) == f32(tr.start_s) and f32(float(s[7])) == f32(tr.limits["u_max"])
        assert int(s[8]) == int(tr.end[2:])
        np.testing.assert_array_equal(np.array(s[9:], dtype=f32), tr.x_end.astype(f32))
        # rdip_control: u = u* - K (x - x*) with the alpha error wrapped, then clipped
        k = tr.n_steps // 2
        dx = 0.01 * np.arange(1, 8)
        dx[1] = 0.1
        u = tr.u_ref[k] - tr.K[k] @ dx
        free, clipped = control[tr.number]
        assert free == pytest.approx(u, rel=2e-4, abs=2e-3)
        assert clipped == float(np.clip(f32(free), -1.0, 1.0))
    for ep, h in enumerate(tables.holds):
        np.testing.assert_array_equal(hold[ep], h.K_d.astype(np.float32))
    # the documented loop: at every step of the tour, the phase's tables (x = 0)
    expected = []
    for p in tables.phases:
        for j in range(p.n_steps):
            if p.kind == "hold":
                x_ref, u_ref, K = p.x_ref, 0.0, tables.hold(p.ep).K_d
            else:
                tr = tables.transition(p.transition)
                x_ref, u_ref, K = tr.x_ref[j], tr.u_ref[j], tr.K[j]
            e = -x_ref.copy()
            e[1:3] = (e[1:3] + np.pi) % (2 * np.pi) - np.pi
            u = np.clip(u_ref - K @ e, -p.u_max, p.u_max)
            expected.append([x_ref[1], u_ref, K[1], u])
    steps, expected = np.array(steps), np.array(expected)
    assert steps.shape == expected.shape == (n_tour, 4)
    np.testing.assert_array_equal(steps[:, :3].astype(f32), expected[:, :3].astype(f32))
    np.testing.assert_allclose(steps[:, 3], expected[:, 3], rtol=1e-4, atol=1e-3)


# ---- CLI and atomicity --------------------------------------------------------------------------


def _parser():
    from rdip.cli.export import register

    parser = argparse.ArgumentParser(prog="rdip")
    register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_cli_command(run_dir, tmp_path, capsys):
    args = _parser().parse_args(
        ["export", "--run", str(run_dir), "--format", "npz", "--out", str(tmp_path / "a.npz")]
    )
    assert args.func(args) == 0
    assert "2 transitions" in capsys.readouterr().out and (tmp_path / "a.npz").exists()
    for argv, match in [
        (["--run", str(tmp_path / "none"), "--format", "c"], "no such run folder"),
        (["--run", str(tmp_path / "empty"), "--format", "csv"], "params.toml: missing"),
    ]:
        (tmp_path / "empty").mkdir(exist_ok=True)
        args = _parser().parse_args(["export", *argv, "--out", str(tmp_path / "x")])
        with pytest.raises(RdipError, match=match):
            args.func(args)
    args = _parser().parse_args(
        ["export", "--run", str(run_dir), "--format", "mat", "--out", str(tmp_path)]
    )
    with pytest.raises(RdipError, match="is a folder"):
        args.func(args)


def test_main_cli_exit_code(run_dir, tmp_path, capsys):
    """Through `rdip.cli.main.main` once `register` is wired into it: one-line error, exit 2."""
    from rdip import cli

    try:
        cli.build_parser().parse_args(["export", "--help"])
    except SystemExit:
        pass
    if "export" not in capsys.readouterr().out:
        pytest.skip("rdip export is not wired into rdip.cli.main yet")
    code = cli.main(["export", "--run", str(tmp_path / "no"), "--format", "c", "--out", "x"])
    err = capsys.readouterr().err
    assert code == 2 and "rdip: error:" in err and "Traceback" not in err
    code = cli.main(
        ["export", "--run", str(run_dir), "--format", "c", "--out", str(tmp_path / "c")]
    )
    assert code == 0 and (tmp_path / "c" / "rdip_tables.h").exists()


@pytest.mark.parametrize("fmt", ["mat", "c", "csv", "npz"])
def test_interrupted_export_leaves_nothing(run_dir, tmp_path, monkeypatch, fmt):
    """Ctrl-C while the output is being written: no output, no temporary files."""
    import rdip.core.fileio

    real = rdip.core.fileio.os.replace
    calls = []

    def interrupt(src, dst):
        calls.append(dst)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(rdip.core.fileio.os, "replace", interrupt)
    out = tmp_path / "out" / f"export.{fmt}"
    with pytest.raises(KeyboardInterrupt):
        export_run(run_dir, fmt, out)
    assert calls, "the writer did not go through rdip.core.fileio"
    assert not out.exists()
    assert _no_leftovers(out.parent) == []


@pytest.mark.parametrize("fmt", ["c", "csv"])
def test_folder_export_replaces_only_its_own_folder(run_dir, tmp_path, monkeypatch, fmt):
    out = tmp_path / fmt
    export_run(run_dir, fmt, out)
    first = sorted(p.name for p in out.iterdir())
    # interrupted at the very last step (the rename into place): the old export stays whole
    import rdip.core.outputs as folder

    real = folder.os.rename
    hit = []

    def interrupt(src, dst):
        if Path(dst) == out and not hit:
            hit.append(src)
            raise KeyboardInterrupt
        return real(src, dst)

    monkeypatch.setattr(folder.os, "rename", interrupt)
    with pytest.raises(KeyboardInterrupt):
        export_run(run_dir, fmt, out)
    monkeypatch.undo()
    assert hit, "the final rename was not reached"
    assert sorted(p.name for p in out.iterdir()) == first
    assert _no_leftovers(tmp_path) == []
    # an unchanged earlier export is replaced whole
    export_run(run_dir, fmt, out)
    assert sorted(p.name for p in out.iterdir()) == first
    # a file the user added, or edited, makes the folder theirs: refused, kept, unless --force
    (out / "notes.txt").write_text("mine")
    with pytest.raises(RdipError, match=r"notes\.txt: was added after rdip wrote"):
        export_run(run_dir, fmt, out)
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    edited = out / ("rdip_tables.c" if fmt == "c" else "transitions.csv")
    edited.write_text("my edit")
    with pytest.raises(RdipError, match="changed since rdip wrote it"):
        export_run(run_dir, fmt, out)
    assert edited.read_text() == "my edit"
    export_run(run_dir, fmt, out, force=True)
    assert sorted(p.name for p in out.iterdir()) == first and edited.read_text() != "my edit"
    # a folder of other files is never replaced
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    with pytest.raises(RdipError, match="was not written by rdip"):
        export_run(run_dir, fmt, other)
    assert (other / "thesis.tex").exists()
