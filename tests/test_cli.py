"""The `rdip` command line: params, equilibria, transitions, one-line errors, the entry point."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rdip import Params
from rdip.cli.main import main
from rdip.core.equilibria import analyse_equilibrium, equilibria

DEFAULT_HASH = "f4c2397704c9c577"
NUMBER = r"[+-]?\d+(?:\.\d+)?(?:e[+-]?\d+)?"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def ep_blocks(out: str) -> dict[str, str]:
    """The `equilibria` output split into one text block per EP."""
    parts = re.split(r"^(EP\d)\b", out, flags=re.MULTILINE)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts), 2)}


def printed_eigenvalues(block: str) -> list[complex]:
    """Parse '  eigenvalues [1/s]: -0.00117±13.46j  +0  +5.838' (pairs shown once, as ±)."""
    line = next(ln for ln in block.splitlines() if "eigenvalues" in ln)
    values: list[complex] = []
    for tok in line.split(":", 1)[1].split():
        m = re.fullmatch(rf"({NUMBER})±({NUMBER})j", tok)
        if m:
            re_, im = float(m[1]), float(m[2])
            values += [complex(re_, im), complex(re_, -im)]
        else:
            values.append(complex(float(tok), 0.0))
    return values


def bad_params_file(tmp_path: Path) -> Path:
    path = tmp_path / "bad rig.toml"
    text = Params().to_toml_text().replace("M2    = 0.132", "M2    = -0.132")
    assert "-0.132" in text
    path.write_text(text)
    return path


# ---- rdip params --------------------------------------------------------------------------------


def test_params_prints_every_field_and_the_hash(capsys):
    rc, out, err = run(capsys, "params")
    assert rc == 0 and err == ""
    assert DEFAULT_HASH in out
    rows = {ln.split()[0]: ln.split()[1] for ln in out.splitlines() if ln.split()}
    for name, unit, _ in Params.fields():
        assert name in rows, name
        assert float(rows[name]) == pytest.approx(getattr(Params(), name), rel=1e-6), name
        line = next(ln for ln in out.splitlines() if ln.split() and ln.split()[0] == name)
        assert unit in line
    assert "h1=" in out and "h9=" in out


def test_params_from_a_file(capsys, tmp_path):
    path = tmp_path / "rig.toml"
    p = Params().replace(M1=0.25)
    p.to_toml(path)
    rc, out, _ = run(capsys, "params", "--params", str(path))
    assert rc == 0
    assert str(path) in out and p.content_hash() in out and DEFAULT_HASH not in out
    assert re.search(r"^M1\s+0\.25\s", out, flags=re.MULTILINE)


def test_write_template_round_trips(capsys, tmp_path):
    out_file = tmp_path / "template.toml"
    rc, out, err = run(capsys, "params", "--write-template", str(out_file))
    assert rc == 0 and err == ""
    assert str(out_file) in out and DEFAULT_HASH in out
    loaded = Params.from_toml(out_file)
    assert loaded == Params()
    assert loaded.content_hash() == DEFAULT_HASH


def test_write_template_of_a_custom_file(capsys, tmp_path):
    src = tmp_path / "src.toml"
    custom = Params().replace(r2=-0.01, c2=0.0)
    custom.to_toml(src)
    dst = tmp_path / "dst.toml"
    assert run(capsys, "params", "--params", str(src), "--write-template", str(dst))[0] == 0
    assert Params.from_toml(dst) == custom


def test_write_template_refuses_to_overwrite(capsys, tmp_path):
    out_file = tmp_path / "template.toml"
    out_file.write_text("keep me\n")
    rc, out, err = run(capsys, "params", "--write-template", str(out_file))
    assert rc == 2 and out == ""
    assert err.startswith("rdip: error:") and str(out_file) in err and "--force" in err
    assert out_file.read_text() == "keep me\n"
    rc, _, _ = run(capsys, "params", "--write-template", str(out_file), "--force")
    assert rc == 0
    assert Params.from_toml(out_file) == Params()


# ---- rdip equilibria ----------------------------------------------------------------------------


def test_equilibria_output(capsys):
    rc, out, err = run(capsys, "equilibria")
    assert rc == 0 and err == ""
    assert DEFAULT_HASH in out
    blocks = ep_blocks(out)
    assert list(blocks) == ["EP0", "EP1", "EP2", "EP3"]
    assert "UNSTABLE" not in blocks["EP0"] and "stable" in blocks["EP0"]
    for name in ("EP1", "EP2", "EP3"):
        assert "UNSTABLE" in blocks[name], name
    assert out.count("rank 7/7 (Krylov)") == 4
    assert out.count("PBH rank 7/7") == 4
    assert "DEFICIENT" not in out
    assert "Down-Up" in blocks["EP1"] and "(0, -pi, -pi)" in blocks["EP1"]
    assert "(0, 0, 0)" in blocks["EP3"]


def test_equilibria_eigenvalues_match_the_analysis(capsys):
    _, out, _ = run(capsys, "equilibria")
    blocks = ep_blocks(out)
    for ep in equilibria(2):
        an = analyse_equilibrium(ep)
        printed = np.array(printed_eigenvalues(blocks[ep.name]))
        assert printed.size == 7, ep.name
        # Every printed value is an analysed one at the printed precision (4 digits), and
        # vice versa.
        for lam in an.eigenvalues:
            err = np.abs(printed - lam)
            assert err.min() <= 1e-3 * abs(lam) + 1e-4, (ep.name, lam, printed)
        max_re = float(re.search(rf"max Re = ({NUMBER})", blocks[ep.name])[1])
        assert max_re == pytest.approx(an.eigenvalues.real.max(), rel=1e-3, abs=1e-6)


def test_equilibria_ep3_positive_eigenvalue(capsys):
    _, out, _ = run(capsys, "equilibria")
    printed = printed_eigenvalues(ep_blocks(out)["EP3"])
    positive = sorted(v.real for v in printed if v.real > 0)
    assert positive == pytest.approx([5.838, 13.46], abs=5e-4)
    assert "+13.46" in ep_blocks(out)["EP3"]


def test_equilibria_with_other_params(capsys, tmp_path):
    path = tmp_path / "heavy.toml"
    p = Params().replace(M2=0.3)
    p.to_toml(path)
    _, out, _ = run(capsys, "equilibria", "--params", str(path))
    assert p.content_hash() in out
    an = analyse_equilibrium(equilibria(2)[3], p)
    max_re = float(re.search(rf"max Re = ({NUMBER})", ep_blocks(out)["EP3"])[1])
    assert max_re == pytest.approx(an.eigenvalues.real.max(), rel=1e-3)
    assert abs(max_re - 13.46) > 0.1  # the file really was used


# ---- rdip transitions ---------------------------------------------------------------------------


def test_transitions_table(capsys):
    rc, out, err = run(capsys, "transitions")
    assert rc == 0 and err == ""
    rows = [ln.split() for ln in out.splitlines() if re.match(r"^\d+\s", ln)]
    assert [int(r[0]) for r in rows] == list(range(1, 13))
    assert "Eulerian" in out
    row3 = next(ln for ln in out.splitlines() if ln.startswith("3 "))
    assert "EP2 -> EP3" in row3 and "(0, 2 pi, 0)" in row3 and "2.921" in row3
    row4 = next(ln for ln in out.splitlines() if ln.startswith("4 "))
    assert row4.split()[-4:-1] == ["1.5", "12", "70"]


def test_transitions_with_a_catalogue_that_does_not_chain(capsys, tmp_path):
    path = tmp_path / "cat.toml"
    path.write_text(
        'schema = 1\nname = "two"\n'
        '[[transition]]\nnumber = 1\nstart = "EP0"\nend = "EP3"\nT = 2.5\n'
        "theta_max = 1.5\ntheta_dot_max = 7.0\nu_max = 50.0\nalpha_bounds = [-4.0, 1.0]\n"
        '[[transition]]\nnumber = 2\nstart = "EP1"\nend = "EP0"\nT = 1.8\n'
        "theta_max = 1.5\ntheta_dot_max = 7.0\nu_max = 50.0\n"
    )
    rc, out, _ = run(capsys, "transitions", "--catalogue", str(path))
    assert rc == 0
    assert "Eulerian" not in out and "does not chain" in out
    assert "alpha in [-4.0, 1.0]" in out
    assert len([ln for ln in out.splitlines() if re.match(r"^\d+\s", ln)]) == 2


# ---- errors -------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["params", "equilibria", "transitions"])
def test_bad_params_file_is_one_line_error(capsys, tmp_path, command):
    path = bad_params_file(tmp_path)
    rc, out, err = run(capsys, command, "--params", str(path))
    assert rc == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("rdip: error:")
    assert str(path) in lines[0] and "'M2'" in lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("content", "needle"),
    [(None, "no such parameter file"), ("M1 = = 1\n", "not valid TOML"), ("M1 = 0.2\n", "'M2'")],
)
def test_other_bad_params_files(capsys, tmp_path, content, needle):
    path = tmp_path / "p.toml"
    if content is not None:
        path.write_text(content)
    rc, _, err = run(capsys, "equilibria", "--params", str(path))
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("rdip: error:")
    assert str(path) in err and needle in err


def test_bad_catalogue_is_one_line_error(capsys, tmp_path):
    path = tmp_path / "cat.toml"
    path.write_text('schema = 1\n[[transition]]\nnumber = 4\nstart = "EP9"\n')
    rc, out, err = run(capsys, "transitions", "--catalogue", str(path))
    assert rc == 2 and out == ""
    assert len(err.splitlines()) == 1 and err.startswith("rdip: error:")
    assert str(path) in err and "transition 4" in err


def test_directory_as_params_file(capsys, tmp_path):
    rc, _, err = run(capsys, "equilibria", "--params", str(tmp_path))
    assert rc == 2 and err.startswith("rdip: error:")


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["nonsense"])
    assert exc.value.code == 2
    assert "nonsense" in capsys.readouterr().err


# ---- the installed console script -------------------------------------------------------------


def test_console_script(tmp_path):
    script = Path(sys.executable).with_name("rdip")
    exe = str(script) if script.exists() else shutil.which("rdip")
    assert exe, "the rdip console script is not installed"
    proc = subprocess.run(
        [exe, "equilibria"], cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert list(ep_blocks(proc.stdout)) == ["EP0", "EP1", "EP2", "EP3"]
    assert proc.stdout.count("rank 7/7 (Krylov)") == 4
    assert list(tmp_path.iterdir()) == []  # wrote nothing


# ---- rdip hold ----------------------------------------------------------------------------------


def printed_hold(out: str) -> dict[str, tuple[np.ndarray, float]]:
    """Per EP: the printed K_d (7,) and the delay margin [ms]."""
    result = {}
    for name, block in ep_blocks(out).items():
        k = re.search(r"K_d = \[([^\]]*)\]", block)[1]
        delay = re.search(rf"delay margin ({NUMBER}) ms", block)[1]
        result[name] = (np.array([float(v) for v in k.split(",")]), float(delay))
    return result


def test_hold_prints_the_design_s_gains_and_the_stiffer_default_keeps_margin(capsys):
    from rdip.design import load_design
    from rdip.feedback.hold import hold_gains

    rc, out, err = run(capsys, "hold", "--design", "paper")
    assert rc == 0 and err == "" and "design 'paper'" in out
    paper = printed_hold(out)
    for ep in equilibria(2):
        np.testing.assert_allclose(paper[ep.name][0], hold_gains(ep).K_d[0], atol=6e-4)
    rc, out, _ = run(capsys, "hold")
    d = load_design(None)
    assert rc == 0 and f"design '{d.name}'" in out
    stiff = printed_hold(out)
    for ep in equilibria(2):
        K = hold_gains(ep, Q=d.hold.Q, R=d.hold.R).K_d[0]
        np.testing.assert_allclose(stiff[ep.name][0], K, atol=6e-4)
        # A stiffer loop has less delay margin, but still far more than the rig's one sample
        # of computation delay and 3 ms of drive lag.
        assert 4.0 * 4 < stiff[ep.name][1] <= paper[ep.name][1]


def test_hold_with_a_bad_design_is_one_line_error(capsys, tmp_path):
    rc, out, err = run(capsys, "hold", "--design", str(tmp_path / "none.toml"))
    assert rc == 2 and out == "" and len(err.splitlines()) == 1 and "none.toml" in err
