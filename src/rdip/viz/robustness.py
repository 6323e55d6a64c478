"""Figures of the robustness benchmark (`rdip robustness`, docs/reference/robustness.md), drawn from the
content of its robustness.json (rdip.experiment.records.robustness.robustness_doc), so the report
can redraw them from the file alone:

  figure_levels       success rate [%] versus level, one panel per axis (parameters: one thin
                      line per parameter, their mean and their worst)
  figure_transitions  success rate per transition (rows) and level (columns), one heat map per
                      axis (parameters: the mean over the parameters)
  figure_parameters   success rate per parameter (rows) and level (columns), the mean over the
                      transitions; levels that are no rigid body hatched
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure


def _rates(rows) -> np.ndarray:
    """A JSON rates table (null: not flown) as a float array with NaN."""
    return np.array([[np.nan if v is None else v for v in r] for r in rows], dtype=float)


def _mean_rows(a: np.ndarray) -> np.ndarray:
    """Mean over the last axis ignoring NaN; NaN where a row has no value."""
    n = (~np.isnan(a)).sum(axis=-1)
    return np.where(n > 0, np.nansum(a, axis=-1) / np.maximum(n, 1), np.nan)


def _grid(n: int, width: float, height: float):
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(width * cols, height * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes


def _title(a: dict) -> str:
    return f"{a['name']}: score {a['score']:.2f}"


def figure_levels(doc: dict) -> Figure:
    """Success rate [%] (over the transitions and trials) versus level, one panel per axis."""
    fig, panels = _grid(len(doc["axes"]), 3.6, 2.8)
    for ax, a in zip(panels, doc["axes"], strict=False):
        x = np.asarray(a["levels"], dtype=float)
        if a.get("parameters"):
            per = np.array(
                [_mean_rows(_rates(p["success_rate"])) for p in a["parameters"].values()]
            )
            for row in per:
                ax.plot(x, 100 * row, "-", lw=0.6, color="0.75")
            low = np.where(np.isnan(per), np.inf, per).min(axis=0)
            worst = np.where(np.isinf(low), np.nan, low)  # a level no parameter flies: none
            ax.plot(x, 100 * worst, "-", lw=1.4, color="tab:red", label="worst parameter")
            mean = _mean_rows(_rates(a["success_rate"]))
            ax.plot(x, 100 * mean, "-o", ms=2.5, lw=1.6, color="tab:blue", label="mean")
            ax.legend(fontsize=7, loc="lower center")
        else:
            ax.plot(x, 100 * _mean_rows(_rates(a["success_rate"])), "-o", ms=3, lw=1.4)
        ax.axvline(a["nominal"], ls="--", lw=0.8, color="0.4")
        ax.set_ylim(-5, 105)
        ax.set_xlabel(f"{a['label']} [{a['unit']}]", fontsize=8)
        ax.set_ylabel("success [%]", fontsize=8)
        ax.set_title(_title(a), fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"Robustness per axis (each transition flown alone; nominal dashed): score "
        f"{doc['score']:.3f} over {len(doc['axes'])} axes"
    )
    return fig


def _ticks(n: int, nominal_index: int, most: int) -> list[int]:
    """Tick positions for n levels: evenly spaced, both ends and the nominal level."""
    step = max(1, math.ceil((n - 1) / (most - 1)))
    return sorted({0, n - 1, nominal_index, *range(0, n, step)})


def _heat(ax, rates, xlabels, ylabels, nominal_index=0, max_ticks=6, hatch_nan=False):
    import matplotlib as mpl

    cmap = mpl.colormaps["RdYlGn"].with_extremes(bad="0.85")  # grey: not flown
    im = ax.imshow(100 * rates, vmin=0, vmax=100, cmap=cmap, aspect="auto", interpolation="nearest")
    ticks = _ticks(len(xlabels), nominal_index, max_ticks)
    ax.set_xticks(ticks, [f"{xlabels[i]:g}" for i in ticks], fontsize=7)
    ax.set_yticks(range(len(ylabels)), [str(v) for v in ylabels], fontsize=7)
    if hatch_nan:
        for i, j in zip(*np.nonzero(np.isnan(rates)), strict=True):
            ax.add_patch(
                mpl.patches.Rectangle(
                    (j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", lw=0, color="0.5"
                )
            )
    return im


def figure_transitions(doc: dict) -> Figure:
    """Success rate per transition and level, one heat map per axis."""
    n_tr = len(doc["transitions"])
    fig, panels = _grid(len(doc["axes"]), 3.6, 0.9 + 0.22 * n_tr)
    im = None
    for ax, a in zip(panels, doc["axes"], strict=False):
        rates = _rates(a["success_rate"]).T  # (transitions, levels)
        im = _heat(ax, rates, a["levels"], doc["transitions"], a["levels"].index(a["nominal"]))
        ax.set_xlabel(f"{a['label']} [{a['unit']}]", fontsize=8)
        ax.set_ylabel("transition", fontsize=8)
        ax.set_title(_title(a), fontsize=9)
    if im is not None:
        fig.colorbar(im, ax=list(panels), label="success rate [%]", shrink=0.8)
    fig.suptitle("Success rate per transition and level (parameters: mean over the parameters)")
    return fig


def figure_parameters(doc: dict) -> Figure:
    """Success rate per parameter and level (mean over the transitions); hatched: no rigid
    body, not flown. A note when the parameters axis was not run."""
    par = next((a for a in doc["axes"] if a.get("parameters")), None)
    if par is None:
        fig = Figure(figsize=(6, 1.5), layout="constrained")
        ax = fig.subplots()
        ax.axis("off")
        ax.text(0.5, 0.5, "the parameters axis was not run", ha="center", va="center")
        return fig
    names = list(par["parameters"])
    rates = np.array([_mean_rows(_rates(p["success_rate"])) for p in par["parameters"].values()])
    fig = Figure(figsize=(9, 1.2 + 0.28 * len(names)), layout="constrained")
    ax = fig.subplots()
    nominal = par["levels"].index(par["nominal"])
    im = _heat(ax, rates, par["levels"], names, nominal, max_ticks=11, hatch_nan=True)
    ax.set_xlabel(f"parameter scaled by 1 + e, e [{par['unit']}]")
    ax.set_ylabel("parameter")
    fig.colorbar(im, ax=ax, label="success rate [%] over the transitions")
    ax.set_title(
        f"Each parameter alone (hatched: no rigid body, not flown): score {par['score']:.3f}"
    )
    return fig
