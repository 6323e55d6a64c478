"""The writers of the run folder (its layout and readers: rdip.experiment.runfolder, whose
names every file here is written under).

`write_run_folder`: everything `rdip run --out DIR` records, staged and renamed into place
(complete or absent), report.html last, built from the staged files. `write_montecarlo`: a
robustness study, into its own folder or beside a run's files; `write_robustness`: the per-axis
robustness benchmark, likewise (`robustness_doc`, `robustness_csv`: its JSON and CSV).
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.equilibria import equilibria
from rdip.core.fileio import atomic_write_text
from rdip.core.model import STATE_NAMES
from rdip.core.outputs import (
    MARKER,
    OutputError,
    check_output_folder,
    output_folder,
    read_marker,
    verify_folder,
    write_marker,
)
from rdip.core.params import Params
from rdip.experiment import runfolder as rf

if TYPE_CHECKING:
    from rdip.experiment.montecarlo import MonteCarloStudy, TrialResult
    from rdip.experiment.robustness import CaseResult
    from rdip.experiment.robustness_score import RobustnessStudy
    from rdip.experiment.tour import RunResult


def _csv(header: str, cols: list[np.ndarray], fmt: str = "%.17g") -> str:
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), fmt=fmt, delimiter=",", header=header, comments="")
    return buf.getvalue()


def _json(doc) -> str:
    return json.dumps(doc, indent=1) + "\n"


def hold_records(res: RunResult) -> list[dict]:
    """holds.json's entries: every equilibrium, K_d from the schedule's hold phase where the tour
    holds there (what the controller ran), K_c from the run's hold design (`res.holds`, made
    with the weights Q_HOLD, R_HOLD that `build_schedule` uses too)."""
    from rdip.feedback.hold import Q_HOLD, R_HOLD

    ran = {ph.equilibrium.name: ph.K[0] for ph in res.schedule.phases if ph.kind == "hold"}
    out = []
    for ep in equilibria(2):
        d = res.holds[ep.name]
        out.append(
            {
                "name": ep.name,
                "label": ep.label,
                "index": ep.index,
                "in_schedule": ep.name in ran,
                "x_ep": ep.state.tolist(),
                "K_d": np.asarray(ran.get(ep.name, d.K_d[0]), dtype=float).tolist(),
                "K_c": d.K_c[0].tolist(),
                "Q": Q_HOLD.tolist(),
                "R": R_HOLD.tolist(),
                "dt_s": d.dt,
            }
        )
    return out


def _gains_meta(number: int, d) -> dict:
    from rdip.feedback.tracking import Q_TRACK, R_TRACK

    return {
        "transition": number,
        "sign_convention": rf.SIGN_CONVENTION,
        "state_order": list(STATE_NAMES),
        "source": "discrete-time Riccati recursion on the exact 1 kHz ZOH "
        "discretisation; row k applies over [t_k, t_k + 1 ms)",
        "Q": np.diag(Q_TRACK).tolist(),
        "R": R_TRACK.ravel().tolist(),
        "H": "discrete hold-LQR Riccati matrix at the target equilibrium",
        "dt_s": d.dt,
        "spikes": d.spikes(),
    }


def write_run_folder(
    out: Path,
    res: RunResult,
    summary: dict,
    summary_text: str,
    tour_figure,
    gains_figure,
    force: bool = False,
    cache_dir: Path | None = None,
    extra=None,
) -> None:
    """Write the whole run folder atomically (complete or absent), report.html last (built from
    the staged files). `summary` / `summary_text`: summary.json / summary.txt; the figures are
    Matplotlib figures of Figure 11 (the tour) and Figure 10 (the showcase's gains);
    `extra(stage)` writes a run's further files (a HIL run's link timing) before the report."""
    from rdip.experiment.loop import MODES
    from rdip.experiment.report import write_report
    from rdip.feedforward.batch import write_items
    from rdip.viz.feedforward import save_figure

    with output_folder(Path(out), rf.KIND, force, cache_dir) as stage:
        write_items(stage, res.items)
        for number, d in res.designs.items():
            atomic_write_text(
                stage / rf.gains_name(number), _csv(rf.GAINS_HEADER, [d.t[:-1], d.K_d])
            )
            atomic_write_text(stage / rf.gains_sidecar_name(number), _json(_gains_meta(number, d)))
            if d.K_c is not None:
                text = _csv(rf.GAINS_HEADER, [d.t, d.K_c])
                atomic_write_text(stage / rf.gains_continuous_name(number), text)
        holds = {
            "format": rf.HOLDS_FORMAT,
            "format_version": rf.HOLDS_FORMAT_VERSION,
            "sign_convention": rf.HOLD_SIGN_CONVENTION,
            "state_order": list(STATE_NAMES),
            "params_hash": res.params.content_hash(),
            "holds": hold_records(res),
        }
        atomic_write_text(stage / rf.HOLDS, _json(holds))
        res.params.to_toml(stage / rf.PARAMS, {"role": "controller model"})
        res.design.to_toml(stage / rf.DESIGN, {"role": "the design this run flew"})
        plant_meta = (
            {
                "role": "the rig's parameters are unknown (a run over a link): the controller's "
                "model repeated",
                "profile": res.profile.name,
            }
            if res.plant_kind == "hil"
            else {"role": "simulated rig", "profile": res.profile.name, "seed": res.seed}
        )
        res.plant_params.to_toml(stage / rf.PLANT_PARAMS, plant_meta)
        log = res.log
        cols = [log.t, log.mode, log.transition, log.y, log.x_est, log.x_ref, log.x_true]
        text = _csv(rf.EXPERIMENT_HEADER, [*cols, log.u, log.u_actual], rf.EXPERIMENT_FMT)
        atomic_write_text(stage / rf.EXPERIMENT, text)
        atomic_write_text(stage / rf.MODES_JSON, json.dumps({"mode": list(MODES)}) + "\n")
        atomic_write_text(stage / rf.SUMMARY, _json(summary))
        atomic_write_text(stage / rf.SUMMARY_TEXT, summary_text + "\n")
        save_figure(tour_figure, stage / rf.FIGURE_TOUR)
        save_figure(gains_figure, stage / rf.FIGURE_GAINS)
        if extra is not None:
            extra(stage)
        write_report(stage, stage / rf.REPORT)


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


def is_run_folder(out: Path) -> bool:
    """`out` is a run folder a robustness study is added to (it has summary.json)."""
    return (Path(out) / rf.SUMMARY).is_file()


def check_montecarlo_out(
    out: Path, params: Params, force: bool = False, cache_dir=None, inputs=()
) -> None:
    """Refuse, with one line, an `rdip montecarlo --out` rdip must not write, before any trial
    runs. A run folder (it has summary.json) takes the study beside its files: it must be a
    real folder, unchanged since rdip wrote it (`verify_folder`), of the same parameters, and
    every study file already there must be one rdip wrote (a user's file of that name is
    replaced only with `force`). Anything else is a study folder of its own
    (`check_output_folder`, kind montecarlo)."""
    _check_study_out(out, params, rf.MONTECARLO_KIND, rf.MONTECARLO_FILES, force, cache_dir, inputs)


def _check_study_out(out, params, kind, files, force, cache_dir, inputs) -> None:
    """`check_montecarlo_out` for a study of folder kind `kind` writing `files`."""
    out = Path(out)
    if out.is_symlink() or not is_run_folder(out):
        check_output_folder(out, kind, force, cache_dir, inputs)
        return
    if read_marker(out) is None:
        raise OutputError(
            f"{out}: a run folder without the rdip marker {MARKER} (an older rdip wrote it), so "
            "rdip cannot verify it: re-run it, or give the study a folder of its own"
        )
    run_hash = rf.read_params(out).content_hash()
    if run_hash != params.content_hash():
        raise rf.RunFolderError(
            f"{out}: a run folder for parameters {run_hash}; this study is for "
            f"{params.content_hash()}: write it to a folder of its own"
        )
    verify_folder(out, rf.KIND)  # never sign a tampered run folder anew
    listed = read_marker(out)["files"]
    for name in (*files, rf.REPORT):
        path = out / name
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise OutputError(f"{path}: is a link or not a regular file; rdip does not replace it")
        if path.exists() and name not in listed and not force:
            raise OutputError(
                f"{path}: was not written by rdip; adding the study to {out} would overwrite "
                "it: move it away, choose another --out, or pass --force"
            )
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: the run folder is not writable")


def _write_study(out: Path, kind: str, files, write, params, force, cache_dir) -> list[str]:
    """Write a study's `files` with `write(folder)`: into a run folder beside its files (the
    report rebuilt, the marker extended), else into a study folder of its own, staged."""
    from rdip.experiment.report import write_report

    _check_study_out(out, params, kind, files, force, cache_dir, ())
    if is_run_folder(out) and not out.is_symlink():
        names = [*files, rf.REPORT]
        listed = set(read_marker(out)["files"])
        write(out)
        write_report(out, out / rf.REPORT)
        write_marker(out, rf.KIND, names=listed | set(names))
        return names
    with output_folder(out, kind, force, cache_dir) as stage:
        write(stage)
    return list(files)


def write_montecarlo(
    out: Path,
    study: MonteCarloStudy,
    results: list[TrialResult],
    params,
    profile,
    text: str,
    force: bool = False,
    cache_dir=None,
) -> list[str]:
    """A robustness study's files (`runfolder.MONTECARLO_FILES`; `text`: the table). Into a new or
    earlier study folder: staged, complete or absent. Into a run folder (it has summary.json):
    each file atomically beside the run's files, and report.html rebuilt to show the study; the
    marker then lists the run's files and these (never a file the user put there). What `out`
    may be: `check_montecarlo_out`."""
    from rdip.viz.experiment import figure_montecarlo
    from rdip.viz.feedforward import save_figure

    lines = ["level,trial,fault," + ",".join(f"ok_{n}" for n in study.transitions)]
    for r in results:
        ok = ",".join(str(int(v)) for v in r.success)
        lines.append(f"{r.level:g},{r.trial},{json.dumps(r.fault or '')},{ok}")

    def write(folder: Path) -> None:
        atomic_write_text(folder / rf.MONTECARLO_TEXT, text)
        atomic_write_text(folder / rf.MONTECARLO, _json(montecarlo_doc(study, params, profile)))
        atomic_write_text(folder / rf.TRIALS, "\n".join(lines) + "\n")
        fig = figure_montecarlo(study.levels, study.rates)
        save_figure(fig, folder / rf.FIGURE_MONTECARLO)

    return _write_study(
        Path(out), rf.MONTECARLO_KIND, rf.MONTECARLO_FILES, write, params, force, cache_dir
    )


# ---- the robustness benchmark (`rdip robustness --out`) ----------------------------------------


def check_robustness_out(
    out: Path, params: Params, force: bool = False, cache_dir=None, inputs=()
) -> None:
    """`check_montecarlo_out` for the robustness benchmark (its own folder: kind robustness)."""
    _check_study_out(out, params, rf.ROBUSTNESS_KIND, rf.ROBUSTNESS_FILES, force, cache_dir, inputs)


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
        "format": rf.ROBUSTNESS_FORMAT,
        "format_version": rf.ROBUSTNESS_FORMAT_VERSION,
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
    """robustness.csv: one row per job (ROBUSTNESS_HEADER; seed = the job's trial index)."""
    lines = [rf.ROBUSTNESS_HEADER]
    for r in results:
        c = r.case
        lines.append(
            f"{c.axis},{c.parameter},{c.level:g},{c.trial},{c.transition},{int(r.success)},"
            f"{r.error:.6g},{json.dumps(r.fault or '')}"
        )
    return "\n".join(lines) + "\n"


def write_robustness(
    out: Path,
    study: RobustnessStudy,
    results: list[CaseResult],
    params: Params,
    profile,
    text: str,
    settings: dict,
    force: bool = False,
    cache_dir=None,
) -> list[str]:
    """The benchmark's files (`runfolder.ROBUSTNESS_FILES`; `text` the table), into a folder of
    its own or beside a run folder's files, as `write_montecarlo`; returns the names written."""
    from rdip.viz.feedforward import save_figure
    from rdip.viz.robustness import figure_levels, figure_parameters, figure_transitions

    doc = robustness_doc(study, params, profile, settings)

    def write(folder: Path) -> None:
        atomic_write_text(folder / rf.ROBUSTNESS_TEXT, text)
        atomic_write_text(folder / rf.ROBUSTNESS, _json(doc))
        atomic_write_text(folder / rf.ROBUSTNESS_CSV, robustness_csv(results))
        for name, draw in zip(
            rf.ROBUSTNESS_FIGURES,
            (figure_levels, figure_transitions, figure_parameters),
            strict=True,
        ):
            save_figure(draw(doc), folder / name)

    return _write_study(
        Path(out), rf.ROBUSTNESS_KIND, rf.ROBUSTNESS_FILES, write, params, force, cache_dir
    )
