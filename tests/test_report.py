"""`report.html` (rdip.experiment.report.page): one self-contained page with every figure embedded as a PNG
and every table, built from a run folder's files only, written atomically."""

from __future__ import annotations

import base64
import json
import shutil
import struct
from html.parser import HTMLParser
from pathlib import Path

import pytest

from rdip.core.outputs import output_folder
from rdip.experiment.report.page import PNG_SIGNATURE, write_report


class _Page(HTMLParser):
    """Collects img tags, tables (as lists of rows of cell texts) and every URL reference."""

    def __init__(self):
        super().__init__()
        self.images: list[dict] = []
        self.tables: dict[str, list[list[str]]] = {}
        self.urls: list[str] = []
        self.tags: set[str] = set()
        self._table = self._row = self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.add(tag)
        self.urls += [v for k, v in attrs if k in ("src", "href", "action") and v]
        if tag == "img":
            self.images.append(a)
        elif tag == "table":
            self._table = self.tables.setdefault(a.get("id", f"table{len(self.tables)}"), [])
        elif tag == "tr" and self._table is not None:
            self._row = []
            self._table.append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = self._row = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    return page


def _png_size(src: str) -> tuple[int, int]:
    head, _, data = src.partition(",")
    assert head == "data:image/png;base64"
    raw = base64.b64decode(data, validate=True)
    assert raw.startswith(PNG_SIGNATURE) and raw[12:16] == b"IHDR"
    return struct.unpack(">II", raw[16:24])


@pytest.fixture(scope="module")
def run_dir(two_transition) -> Path:
    return two_transition()[1]


def test_report_has_every_figure_and_table(run_dir, tmp_path):
    out = tmp_path / "report.html"
    write_report(run_dir, out)
    page = _parse(out)
    # self-contained: no script, no stylesheet link, no URL other than embedded images
    assert not {"script", "link", "iframe", "object"} & page.tags
    assert all(u.startswith("data:image/png;base64,") for u in page.urls)
    figures = {img["alt"].split(":")[0]: _png_size(img["src"]) for img in page.images}
    assert set(figures) == {"Figure 8", "Figure 9", "Figure 10", "Figure 11"}
    assert all(w > 300 and h > 200 for w, h in figures.values())
    for tid in ("transitions", "parameters", "weights", "gains", "provenance", "solvers"):
        assert tid in page.tables, tid
    summary = json.loads((run_dir / "summary.json").read_text())
    rows = page.tables["transitions"]
    assert len(rows) == 1 + len(summary["transitions"])
    for row, m in zip(rows[1:], summary["transitions"], strict=True):
        side = json.loads((run_dir / f"transition_{m['number']:02d}.json").read_text())
        head = rows[0]
        cell = dict(zip(head, row, strict=True))
        assert int(cell["#"]) == m["number"]
        assert float(cell["J = ∫u² dt [rad²/s³]"]) == pytest.approx(side["energy"], abs=0.006)
        assert float(cell["max |α−α*| [rad]"]) == pytest.approx(
            m["max_abs_alpha_error_rad"], abs=6e-4
        )
        assert float(cell["|u| use [%]"]) == pytest.approx(
            side["verification"]["limit_use_percent"]["u"], abs=0.06
        )
        assert cell["success"] == ("yes" if m["success"] else "NO")
    params = {r[0]: r[1] for r in page.tables["parameters"][1:]}
    assert len(params) == 21 and float(params["M1"]) == 0.187
    prov = dict(page.tables["provenance"][1:])
    assert prov["parameter hash (controller model)"] == summary["params_hash"]
    assert "robustness-absent" in out.read_text()


def test_robustness_section_when_montecarlo_present(run_dir, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    doc = {
        "trials": 4,
        "levels_percent": [5.0, 10.0],
        "seed": 0,
        "transitions": [11, 12],
        "success_rate": [[1.0, 1.0], [0.75, 0.5]],
        "first_level_below_95_percent": 10.0,
        "params_hash": "f4c2397704c9c577",
        "profile": {},
    }
    (run / "montecarlo.json").write_text(json.dumps(doc))
    write_report(run, run / "report.html")
    page = _parse(run / "report.html")
    assert page.tables["montecarlo"][1:] == [["±5 %", "100", "100"], ["±10 %", "75", "50"]]
    alts = [img["alt"] for img in page.images]
    assert "Success rate per transition" in alts  # drawn from the JSON: no PNG in the folder
    for img in page.images:
        _png_size(img["src"])


def test_interrupted_report_leaves_no_file(run_dir, tmp_path, monkeypatch):
    """Ctrl-C while the report is built or written: no report.html, no temporary file."""
    import rdip.viz.feedforward

    def interrupted(*_a, **_k):
        raise KeyboardInterrupt

    out = tmp_path / "report.html"
    monkeypatch.setattr(rdip.viz.feedforward, "figure_inputs", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_report(run_dir, out)
    monkeypatch.undo()
    import rdip.core.fileio

    monkeypatch.setattr(rdip.core.fileio.os, "fsync", interrupted)  # mid-write
    with pytest.raises(KeyboardInterrupt):
        write_report(run_dir, out)
    assert list(tmp_path.iterdir()) == []


def test_report_inside_a_staged_run_folder(run_dir, tmp_path):
    """How `runner.write_run` calls it: built from the staged files, inside the staging
    folder, so an interrupted run leaves neither a run folder nor a report."""
    final = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt), output_folder(final, "run") as stage:
        for p in run_dir.iterdir():
            shutil.copy(p, stage / p.name)
        write_report(stage, stage / "report.html")
        assert (stage / "report.html").exists()
        raise KeyboardInterrupt  # Ctrl-C after the report, before the folder is complete
    assert not final.exists() and list(tmp_path.iterdir()) == []
    with output_folder(final, "run") as stage:
        for p in run_dir.iterdir():
            shutil.copy(p, stage / p.name)
        write_report(stage, stage / "report.html")
    assert len(_parse(final / "report.html").images) == 4
