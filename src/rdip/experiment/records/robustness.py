"""The robustness benchmark's files (`rdip robustness --out`), written and read here:
robustness.json (every figure, level and setting), robustness.csv (one row per job),
robustness.txt (the table) and its three figures (drawn by rdip.viz.robustness from the JSON);
into a folder of its own or beside a run folder's files (rdip.experiment.records.study_folder)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.fileio import atomic_write_text
from rdip.core.params import Params
from rdip.experiment.records.layout import RunFolderError, json_text, read_object
from rdip.experiment.records.study_folder import check_study_out, write_study

if TYPE_CHECKING:
    from rdip.experiment.studies.robustness import CaseResult
    from rdip.experiment.studies.robustness_score import RobustnessStudy

KIND = "robustness"  # the benchmark in a folder of its own
ROBUSTNESS = "robustness.json"  # every figure, level and setting (format FORMAT)
ROBUSTNESS_TEXT = "robustness.txt"  # the table `rdip robustness` prints
ROBUSTNESS_CSV = "robustness.csv"  # one row per job (header HEADER)
FIGURE_ROBUSTNESS = "figure_robustness.png"  # success versus level, one panel per axis
FIGURE_TRANSITIONS = "figure_robustness_transitions.png"  # transitions x levels
FIGURE_PARAMETERS = "figure_robustness_parameters.png"  # parameters x levels
FIGURES = (FIGURE_ROBUSTNESS, FIGURE_TRANSITIONS, FIGURE_PARAMETERS)
FILES = (ROBUSTNESS_TEXT, ROBUSTNESS, ROBUSTNESS_CSV, *FIGURES)
FORMAT, FORMAT_VERSION = "rdip-robustness", 1
HEADER = "axis,parameter,level,seed,transition,success,error_rad,fault"


def _rates(a: np.ndarray) -> list:
    """A rates array as JSON: NaN (a level not flown) as null."""
    return [[None if np.isnan(v) else float(v) for v in row] for row in a]


def _sweep_doc(sweep) -> dict:
    return {
        "score": sweep.score,
        "tolerance": sweep.tolerance,
        "tolerance_at_end": sweep.at_end,
        "success_rate": _rates(sweep.rates),
    }


def robustness_doc(study: RobustnessStudy, params: Params, profile, settings: dict) -> dict:
    """robustness.json: the score, every axis's levels, rates, score and tolerance (per
    parameter for the parameters axis), the seed and trials, the nominal profile, the
    parameters' hash and `settings` (the flight and its success rule)."""
    axes = []
    for a in study.axes:
        ax = a.axis
        doc = {
            "name": ax.name,
            "label": ax.label,
            "unit": ax.unit,
            "nominal": ax.nominal,
            "levels": list(ax.levels),
            "random": ax.random,
            "profile_field": ax.field or None,
            "why": ax.why,
            "trials": a.trials,
            **_sweep_doc(a.sweep),
        }
        if a.parameters is not None:
            doc["parameters"] = {
                name: {**_sweep_doc(s), "unphysical_levels": list(s.unphysical)}
                for name, s in a.parameters.items()
            }
        axes.append(doc)
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "score": study.score,
        "axes_run": [a.axis.name for a in study.axes],
        "seed": study.seed,
        "trials": study.trials,
        "quick": study.quick,
        "transitions": study.transitions,
        "params_hash": params.content_hash(),
        "profile": profile.as_dict(),
        "settings": settings,
        "axes": axes,
    }


def robustness_csv(results: list[CaseResult]) -> str:
    """robustness.csv: one row per job (HEADER; seed = the job's trial index)."""
    lines = [HEADER]
    for r in results:
        c = r.case
        lines.append(
            f"{c.axis},{c.parameter},{c.level:g},{c.trial},{c.transition},{int(r.success)},"
            f"{r.error:.6g},{json.dumps(r.fault or '')}"
        )
    return "\n".join(lines) + "\n"


def check_robustness_out(
    out: Path, params: Params, force: bool = False, cache_dir=None, inputs=()
) -> None:
    """Refuse, with one line, an `rdip robustness --out` rdip must not write, before any flight
    (rdip.experiment.records.study_folder.check_study_out)."""
    check_study_out(out, params, KIND, FILES, force, cache_dir, inputs)


def write_robustness(
    out: Path,
    doc: dict,
    results: list[CaseResult],
    params: Params,
    text: str,
    figures: Callable[[dict, Path], None],
    force: bool = False,
    cache_dir=None,
    rebuild_report: Callable[[Path], None] | None = None,
) -> list[str]:
    """The benchmark's files (`doc`: robustness.json's content, `robustness_doc`; `text` the
    table; `figures(doc, folder)` writes FIGURES) into a folder of its own or beside a run
    folder's files, as rdip.experiment.records.montecarlo; returns the names written."""

    def write(folder: Path) -> None:
        atomic_write_text(folder / ROBUSTNESS_TEXT, text)
        atomic_write_text(folder / ROBUSTNESS, json_text(doc))
        atomic_write_text(folder / ROBUSTNESS_CSV, robustness_csv(results))
        figures(doc, folder)

    return write_study(out, KIND, FILES, write, params, force, cache_dir, rebuild_report)


def read_robustness(run_dir: Path) -> dict | None:
    """robustness.json, or None when the folder holds none. Its format, version and the shapes
    of what the report reads are checked (a RunFolderError naming the file); its checksum is not
    (`rdip robustness` writes it just before it rebuilds the report and re-signs the folder)."""
    path = Path(run_dir) / ROBUSTNESS
    if not path.is_file():
        return None
    doc = read_object(path)
    if doc.get("format") != FORMAT or doc.get("format_version") != FORMAT_VERSION:
        raise RunFolderError(f"{path}: not an {FORMAT} v{FORMAT_VERSION} file")
    numbers = doc.get("transitions")
    axes = doc.get("axes")
    if not (isinstance(numbers, list) and numbers and isinstance(axes, list) and axes):
        raise RunFolderError(f"{path}: expected non-empty 'transitions' and 'axes' lists")
    for a in axes:
        name = a.get("name") if isinstance(a, dict) else None
        levels = a.get("levels") if name else None
        rates = a.get("success_rate") if name else None
        shaped = (
            isinstance(levels, list)
            and isinstance(rates, list)
            and len(rates) == len(levels)
            and all(isinstance(r, list) and len(r) == len(numbers) for r in rates)
        )
        if not (shaped and _is_score(a.get("score"))):
            raise RunFolderError(
                f"{path}: axis {name!r}: expected 'levels', a score in [0, 1] and a "
                "levels x transitions 'success_rate'"
            )
    if not _is_score(doc.get("score")):
        raise RunFolderError(f"{path}: 'score' must be a number in [0, 1]")
    return doc


def _is_score(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= v <= 1.0
