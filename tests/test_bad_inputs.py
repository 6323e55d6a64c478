"""Every case of scripts/bad_inputs.py (the bad inputs of issue 11, item 5, and more of the same
kinds; its table is in docs/reference/reliability.md) exits with code 2 and exactly one line
`rdip: error: ...`, no traceback, no warning, nothing written.

The cases run in-process (one import of rdip for all of them); a few also run as real processes,
as the script runs them all, to check what a terminal shows."""

from __future__ import annotations

import importlib.util
import io
import sys
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from rdip.cli.main import main

_SPEC = importlib.util.spec_from_file_location(
    "bad_inputs", Path(__file__).resolve().parents[1] / "scripts" / "bad_inputs.py"
)
bad_inputs = importlib.util.module_from_spec(_SPEC)
sys.modules["bad_inputs"] = bad_inputs  # dataclasses look their module up while building
_SPEC.loader.exec_module(bad_inputs)
CASES = bad_inputs.CASES


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def run_in_process(case, folder: Path, monkeypatch):
    """(exit code, stdout, stderr, warnings shown, files before) of the case run in `folder`."""
    case.lay_out(folder)
    before = _files(folder)
    monkeypatch.chdir(folder)
    monkeypatch.setenv("RDIP_CACHE", str(folder / "cache"))
    for name, value in case.env.items():
        monkeypatch.setenv(name, value)
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with redirect_stdout(out), redirect_stderr(err):
            try:
                rc = main(list(case.args))
            except SystemExit as e:  # a parse error
                rc = e.code
    return rc, out, err, caught, before


@pytest.mark.parametrize("case", CASES, ids=[c.case for c in CASES])
def test_bad_input_is_one_line_and_exit_code_2(case, tmp_path, monkeypatch):
    rc, out, err, caught, before = run_in_process(case, tmp_path, monkeypatch)
    lines = err.getvalue().splitlines()
    assert rc == 2, (rc, err.getvalue(), out.getvalue())
    assert len(lines) == 1 and lines[0].startswith("rdip: error: "), err.getvalue()
    assert "Traceback" not in err.getvalue()
    shown = [w for w in caught if not issubclass(w.category, DeprecationWarning)]
    assert not shown, [str(w.message) for w in shown]  # a warning would be a second line
    assert _files(tmp_path) - before <= {"cache"}, "a refused command wrote something"


def test_the_table_covers_the_issue_cases():
    """Issue 11 item 5's cases (apart from OSError and --out ones, which are elsewhere)."""
    shown = " ".join(" ".join(c.args) + " " + c.case for c in CASES)
    for needle in (
        "1e300 m",
        "friction 1e300",
        "g = 1e-300",
        "--com 1e300",
        "end_turns of 1e18",
        "--sample-rate nan",
        "without a header line",
        "BOM",
        "no motion",
        "excite sine --duration -5",
        "--tol nan",
        "T = 1e300",
        "--alpha0 nan",
        "--starts -1",
    ):
        assert needle in shown, needle


@pytest.mark.parametrize(
    "name", ["pendulum 1e300 m long", "--sample-rate nan", "recording without a header line"]
)
def test_as_a_real_process(name, tmp_path):
    """What a terminal shows: one line on stderr, nothing on stdout, exit code 2."""
    o = bad_inputs.run_case(next(c for c in CASES if c.case == name), tmp_path / "case")
    assert o.returncode == 2, o.stderr
    assert o.stderr.count("\n") == 1 and o.stderr.startswith("rdip: error: "), o.stderr
    assert o.stdout == ""


def test_markdown_table_escapes_cells():
    o = bad_inputs.Outcome(bad_inputs.Case("a | b", ("x",)), 2, "", "rdip: error: |u| <= 1\n")
    row = bad_inputs.markdown([o]).splitlines()[-1]
    assert row == "| a \\| b | `rdip x` | 2 | rdip: error: \\|u\\| <= 1 |"


DOCS = Path(__file__).resolve().parents[1] / "docs" / "reference" / "reliability.md"


def test_the_docs_table_is_what_the_script_prints(tmp_path, monkeypatch):
    """docs/reference/reliability.md's table of bad inputs is the one scripts/bad_inputs.py
    prints: every case, in order, with what rdip says today (regenerate the section with the
    script when a message changes)."""
    outcomes = []
    for i, case in enumerate(CASES):
        folder = tmp_path / f"case{i:02d}"
        folder.mkdir()
        rc, out, err, _, _ = run_in_process(case, folder, monkeypatch)
        said = bad_inputs.in_folder(err.getvalue(), folder)
        outcomes.append(bad_inputs.Outcome(case, rc, out.getvalue(), said))
    want = bad_inputs.markdown(outcomes).splitlines()
    text = DOCS.read_text()
    section = text[text.index("## Bad inputs") :]
    got = [line for line in section.splitlines() if line.startswith("|")][: len(want)]
    for g, w in zip(got, want, strict=True):
        assert g == w
