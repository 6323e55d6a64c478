"""The robustness benchmark's figures of merit (docs/reference/robustness.md#the-score), from its jobs'
results (rdip.experiment.studies.robustness):

  success rate   per axis, level and transition: the fraction of its trials that succeeded
                 (parameters: per parameter, and averaged over the parameters)
  axis score     the mean success over the axis's levels, transitions and trials; for the
                 parameters axis the mean over the parameters of each one's score
  score          the mean of the axis scores (7 axes: the benchmark's overall score)
  tolerance      the largest d such that every level within d of nominal succeeded on every
                 transition and trial (levels not flown, outside the sweep or no rigid body,
                 do not count); `at_end`: no level failed, so d is the sweep's reach and the
                 tolerance at least that. Parameters: per parameter, and the smallest of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rdip.core.params import Params
from rdip.experiment.studies.robustness import HOLD_BEFORE, CaseResult
from rdip.experiment.studies.robustness_axes import AXES, SWEPT_PARAMETERS, Axis
from rdip.rig.plant import PlantProfile


@dataclass(frozen=True)
class Sweep:
    """One sweep (an axis, or one parameter of the parameters axis): `rates` (n_levels,
    n_transitions) success fraction, NaN where a level was not flown; `score`; `tolerance`
    [the axis's unit] (None when the nominal level itself failed) and `at_end`; `unphysical`:
    the levels that are no rigid body."""

    rates: np.ndarray
    score: float
    tolerance: float | None
    at_end: bool
    unphysical: tuple[float, ...] = ()


@dataclass(frozen=True)
class AxisResult:
    """One axis as run: its definition (`axis.levels` the levels flown), its trials per level,
    its sweep (for parameters: the mean rates over the parameters, the parameters' mean score,
    their smallest tolerance) and, for the parameters axis, each parameter's sweep."""

    axis: Axis
    trials: int
    sweep: Sweep
    parameters: dict[str, Sweep] | None = None


@dataclass(frozen=True)
class RobustnessStudy:
    """The benchmark's verdict: one AxisResult per axis run, in AXES order; `score` the mean of
    their scores; `transitions` in flight order."""

    axes: list[AxisResult]
    transitions: list[int]
    seed: int
    trials: int
    quick: bool
    hold_before: float = HOLD_BEFORE

    @property
    def score(self) -> float:
        return float(np.mean([a.sweep.score for a in self.axes]))

    def axis(self, name: str) -> AxisResult:
        return next(a for a in self.axes if a.axis.name == name)


def tolerance(
    levels: Sequence[float], nominal: float, ok: Sequence[bool | None]
) -> tuple[float | None, bool]:
    """(d, at_end): the largest distance d from `nominal` such that every level within d with
    `ok` not None is True; at_end when none is False. d is None when the nominal level (or the
    nearest flown one) fails."""
    pairs = zip(levels, ok, strict=True)
    flown = [(round(abs(v - nominal), 9), o) for v, o in pairs if o is not None]
    best = None
    for d in sorted({d for d, _ in flown}):
        if not all(o for dd, o in flown if dd == d):
            return best, False
        best = d
    return best, True


def _sweep(axis: Axis, results: list[CaseResult], transitions: list[int], unphysical=()) -> Sweep:
    col = {n: j for j, n in enumerate(transitions)}
    row = {v: i for i, v in enumerate(axis.levels)}
    hits = np.zeros((len(axis.levels), len(transitions)))
    runs = np.zeros_like(hits)
    for r in results:
        i, j = row[r.case.level], col[r.case.transition]
        runs[i, j] += 1
        hits[i, j] += r.success
    rates = np.where(runs > 0, hits / np.maximum(runs, 1), np.nan)
    flown = runs.sum(axis=1) > 0
    ok = [bool((hits[i] == runs[i]).all()) if flown[i] else None for i in range(len(axis.levels))]
    d, at_end = tolerance(axis.levels, axis.nominal, ok)
    score = float(hits.sum() / runs.sum()) if runs.sum() else float("nan")
    return Sweep(rates, score, d, at_end, tuple(unphysical))


def summarise(
    axes: Sequence[Axis],
    results: list[CaseResult],
    unphysical: dict[str, list[float]],
    transitions: list[int],
    seed: int,
    trials: int,
    quick: bool = False,
    hold_before: float = HOLD_BEFORE,
) -> RobustnessStudy:
    """The study's rates, scores and tolerances from its jobs' results."""
    out = []
    for axis in axes:
        mine = [r for r in results if r.case.axis == axis.name]
        n_trials = trials if axis.random else 1
        if axis.name != "parameters":
            out.append(AxisResult(axis, n_trials, _sweep(axis, mine, transitions)))
            continue
        per = {
            name: _sweep(
                axis,
                [r for r in mine if r.case.parameter == name],
                transitions,
                unphysical.get(name, ()),
            )
            for name in SWEPT_PARAMETERS
        }
        sweeps = list(per.values())
        tols = [s.tolerance for s in sweeps]
        stack = np.array([s.rates for s in sweeps])
        flown = (~np.isnan(stack)).sum(axis=0)  # a level no parameter flies stays NaN
        mean = Sweep(
            np.where(flown > 0, np.nansum(stack, axis=0) / np.maximum(flown, 1), np.nan),
            float(np.mean([s.score for s in sweeps])),
            None if any(t is None for t in tols) else min(tols),
            all(s.at_end for s in sweeps),
        )
        out.append(AxisResult(axis, n_trials, mean, per))
    return RobustnessStudy(out, list(transitions), seed, trials, quick, hold_before)


def tolerance_text(sweep: Sweep, unit: str) -> str:
    """'+-7.5 %', '>= 20 ms' (nothing failed), 'none' (the nominal failed)."""
    if sweep.tolerance is None:
        return "none"
    sign = ">= " if sweep.at_end else ""
    return f"{sign}{sweep.tolerance:g} {unit}"


def levels_text(axis: Axis) -> str:
    lv = axis.levels
    return f"{lv[0]:g} .. {lv[-1]:g} {axis.unit} ({len(lv)})"


def score_line(study: RobustnessStudy) -> str:
    """'overall score (mean over the 7 axes): 0.812' (or over the axes run)."""
    n = len(study.axes)
    over = "the 7 axes" if n == len(AXES) else f"{n} of the {len(AXES)} axes"
    return f"overall score (mean over {over}): {study.score:.3f}"


def robustness_table(study: RobustnessStudy) -> str:
    """The axes (levels, trials, score, tolerance), the overall score, then the parameters."""
    from rdip.core.textable import format_table

    rows = [
        [
            a.axis.name,
            levels_text(a.axis),
            a.trials,
            f"{a.sweep.score:.3f}",
            tolerance_text(a.sweep, a.axis.unit),
        ]
        for a in study.axes
    ]
    text = format_table(["axis", "levels", "trials", "score", "tolerance (+-)"], rows)
    text += f"\n{score_line(study)}\n"
    par = next((a for a in study.axes if a.parameters), None)
    if par is not None:
        prow = []
        for name, s in par.parameters.items():
            flown = [v for v in par.axis.levels if v not in s.unphysical]
            span = f"{flown[0]:g} .. {flown[-1]:g} %" if flown else "-"
            prow.append([name, span, f"{s.score:.3f}", tolerance_text(s, "%")])
        text += "\nparameters, each alone (levels that are no rigid body are not flown)\n"
        text += format_table(["parameter", "levels flown", "score", "tolerance (+-)"], prow) + "\n"
    return text


def write_benchmark(
    out,
    study: RobustnessStudy,
    results: list[CaseResult],
    params: Params,
    profile: PlantProfile,
    settings: dict,
    force: bool = False,
    cache_dir=None,
) -> list[str]:
    """Write the benchmark's files (rdip.experiment.records.robustness) with its table and
    figures, into a folder of its own or beside a run folder's files (its report rebuilt);
    returns the names written."""
    from rdip.experiment.records import robustness as rrb
    from rdip.experiment.report.page import write_folder_report
    from rdip.viz.feedforward import save_figure
    from rdip.viz.robustness import figure_levels, figure_parameters, figure_transitions

    def figures(doc: dict, folder) -> None:
        draws = (figure_levels, figure_transitions, figure_parameters)
        for name, draw in zip(rrb.FIGURES, draws, strict=True):
            save_figure(draw(doc), folder / name)

    doc = rrb.robustness_doc(study, params, profile, settings)
    return rrb.write_robustness(
        out, doc, results, params, robustness_table(study), figures, force, cache_dir,
        write_folder_report,
    )  # fmt: skip
