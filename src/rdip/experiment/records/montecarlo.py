"""A Monte Carlo study's files (`rdip montecarlo --out`), written and read here: the table
(montecarlo.txt), every figure and setting (montecarlo.json), one row per trial (trials.csv)
and the heat map (figure_montecarlo.png, drawn by rdip.viz); into a folder of its own or beside
a run folder's files (rdip.experiment.records.study_folder)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rdip.core.fileio import atomic_write_text
from rdip.core.params import Params
from rdip.experiment.records.layout import json_text, read_json
from rdip.experiment.records.study_folder import check_study_out, write_study

if TYPE_CHECKING:
    from rdip.experiment.studies.montecarlo import MonteCarloStudy, TrialResult

KIND = "montecarlo"  # a study in a folder of its own
MONTECARLO = "montecarlo.json"
MONTECARLO_TEXT = "montecarlo.txt"
TRIALS = "trials.csv"
FIGURE_MONTECARLO = "figure_montecarlo.png"
FILES = (MONTECARLO_TEXT, MONTECARLO, TRIALS, FIGURE_MONTECARLO)


def montecarlo_doc(study: MonteCarloStudy, params: Params, profile) -> dict:
    return {
        "trials": study.trials,
        "levels_percent": study.levels,
        "seed": study.seed,
        "transitions": study.transitions,
        "success_rate": study.rates.tolist(),
        "tour_success_rate": study.tour_rates.tolist(),
        "first_level_below_95_percent": study.first_level_below,
        "first_tour_level_below_95_percent": study.first_tour_level_below,
        "design": study.design,
        "params_hash": params.content_hash(),
        "profile": profile.as_dict(),
    }


def trials_csv(study: MonteCarloStudy, results: list[TrialResult]) -> str:
    lines = ["level,trial,fault," + ",".join(f"ok_{n}" for n in study.transitions)]
    for r in results:
        ok = ",".join(str(int(v)) for v in r.success)
        lines.append(f"{r.level:g},{r.trial},{json.dumps(r.fault or '')},{ok}")
    return "\n".join(lines) + "\n"


def check_montecarlo_out(
    out: Path, params: Params, force: bool = False, cache_dir=None, inputs=()
) -> None:
    """Refuse, with one line, an `rdip montecarlo --out` rdip must not write, before any trial
    runs (rdip.experiment.records.study_folder.check_study_out)."""
    check_study_out(out, params, KIND, FILES, force, cache_dir, inputs)


def write_montecarlo(
    out: Path,
    study: MonteCarloStudy,
    results: list[TrialResult],
    params: Params,
    profile,
    text: str,
    figure: Callable[[Path], None],
    force: bool = False,
    cache_dir=None,
    rebuild_report: Callable[[Path], None] | None = None,
) -> list[str]:
    """The study's files (`text`: the table; `figure(path)` writes the heat map's PNG) into a
    new or earlier study folder, staged, or beside a run folder's files (then
    `rebuild_report(folder)`); returns the names written."""

    def write(folder: Path) -> None:
        atomic_write_text(folder / MONTECARLO_TEXT, text)
        atomic_write_text(folder / MONTECARLO, json_text(montecarlo_doc(study, params, profile)))
        atomic_write_text(folder / TRIALS, trials_csv(study, results))
        figure(folder / FIGURE_MONTECARLO)

    return write_study(out, KIND, FILES, write, params, force, cache_dir, rebuild_report)


def read_montecarlo(run_dir: Path) -> dict | None:
    """montecarlo.json, or None when the folder holds no Monte Carlo study."""
    path = Path(run_dir) / MONTECARLO
    return read_json(path) if path.is_file() else None
