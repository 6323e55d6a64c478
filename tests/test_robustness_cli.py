"""`rdip robustness` end to end (rdip.cli.robustness): a quick benchmark on transitions 11 and
12 writes its files into a folder of its own or into a run folder (whose report then shows it);
the scores in robustness.json are the means of robustness.csv's rows; bad input is one line.

The trajectories come from the session's solve cache (the `two_transition_plan` fixture);
the command's own design of the gains runs.
"""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rdip.cli.main import main
from rdip.core.marker import MARKER, folder_problems, read_marker
from rdip.core.params import Params
from rdip.experiment.records import layout as rf
from rdip.experiment.records import robustness as rrb
from rdip.experiment.records.robustness import read_robustness


def _csv_scores(path: Path) -> dict[str, float]:
    """Each axis's score recomputed from robustness.csv alone: the mean success of its rows;
    parameters: the mean over the parameters of each one's mean."""
    rows = list(csv.DictReader(path.open()))
    by: dict[tuple[str, str], list[int]] = {}
    for r in rows:
        by.setdefault((r["axis"], r["parameter"]), []).append(int(r["success"]))
    axes: dict[str, list[float]] = {}
    for (axis, _), ok in by.items():
        axes.setdefault(axis, []).append(float(np.mean(ok)))
    return {a: float(np.mean(v)) for a, v in axes.items()}


def test_a_quick_benchmark_end_to_end(two_transition_catalogue, tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["robustness", "--catalogue", str(two_transition_catalogue), "--quick", "--workers", "2"]
    argv += ["--axes", "lag,parameters,gain,pushes", "--out", str(out), "--no-cache"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == sorted([*rrb.FILES, MARKER])
    assert folder_problems(out, rrb.KIND) == []
    doc = read_robustness(out)
    assert doc["axes_run"] == ["parameters", "lag", "gain", "pushes"]  # the benchmark's order
    assert doc["transitions"] == [11, 12] and doc["quick"] and doc["trials"] == 1
    assert doc["params_hash"] == Params().content_hash()
    assert doc["profile"]["mismatch"] == 0.0
    # the scores, independently from the per-job CSV
    scores = _csv_scores(out / rrb.ROBUSTNESS_CSV)
    for a in doc["axes"]:
        assert a["score"] == pytest.approx(scores[a["name"]], abs=1e-12), a["name"]
    assert doc["score"] == pytest.approx(np.mean(list(scores.values())), abs=1e-12)
    # the nominal level of each axis succeeded on both transitions (the controller works)
    for a in doc["axes"]:
        i = a["levels"].index(a["nominal"])
        assert a["success_rate"][i] == [1.0, 1.0], a["name"]
    lag = next(a for a in doc["axes"] if a["name"] == "lag")
    assert lag["levels"] == [0.0, 3.0, 20.0] and lag["profile_field"] == "lag"
    text = (out / rrb.ROBUSTNESS_TEXT).read_text()
    assert (
        text in cap.out and f"overall score (mean over 4 of the 7 axes): {doc['score']:.3f}" in text
    )
    assert "wrote robustness.txt" in cap.out and "robustness: 2 transitions x 4 axes" in cap.err
    with (out / rrb.ROBUSTNESS_CSV).open() as f:
        assert f.readline().strip() == rrb.HEADER
    # strict JSON (no NaN): a level not flown is null; Iyy1 cannot grow (pendulum 1 is planar)
    strict = json.loads((out / rrb.ROBUSTNESS).read_text(), parse_constant=pytest.fail)
    par = strict["axes"][0]["parameters"]
    assert par["Iyy1"]["unphysical_levels"] == [25.0]
    assert par["Iyy1"]["success_rate"][2] == [None, None]


def test_the_benchmark_joins_a_run_folder_and_its_report(
    two_transition_catalogue, tmp_path, two_transition
):
    run = tmp_path / "run"
    shutil.copytree(two_transition()[1], run)
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.name not in (rf.REPORT, MARKER)}
    argv = ["robustness", "--catalogue", str(two_transition_catalogue), "--quick", "--axes", "lag"]
    assert main([*argv, "--workers", "1", "--out", str(run), "--no-cache"]) == 0
    after = {p.name: p.read_bytes() for p in run.iterdir()}
    assert all(after[k] == v for k, v in before.items())  # the run's own files untouched
    assert set(after) == set(before) | set(rrb.FILES) | {rf.REPORT, MARKER}
    assert folder_problems(run, rf.KIND) == []  # the manifest vouches for the new files too
    assert set(rrb.FILES) <= set(read_marker(run)["files"])
    page = (run / rf.REPORT).read_text()
    for ident in ("sec-robustness-benchmark", "robustness-axes", "robustness-score"):
        assert f'id="{ident}"' in page
    assert page.count("data:image/png;base64,") >= 4 + len(rrb.FIGURES)

    from rdip.experiment.records.robustness import check_robustness_out

    with pytest.raises(rf.RunFolderError, match="folder of its own"):
        check_robustness_out(run, Params().replace(M1=0.2))


def test_bad_input_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["robustness", "--axes", "lag,wind"])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err
    assert "unknown robustness axis 'wind'" in err and "parameters, delay, noise" in err
    bad = tmp_path / "robustness.json"
    for text in ("[1]", '{"format": "rdip-robustness", "format_version": 1, "axes": []}'):
        bad.write_text(text)
        with pytest.raises(rf.RunFolderError, match=r"robustness\.json: "):
            read_robustness(tmp_path)
    assert read_robustness(tmp_path / "none") is None
