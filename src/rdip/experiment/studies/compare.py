"""Designs side by side on the evaluation seed (`rdip compare`): for each, whole tours at each
perturbation level (`rdip montecarlo`), every axis of the robustness benchmark (`rdip
robustness`) and the feedforward's energy (the sum over its transitions of the integral of
u^2 dt). The README's results table is this command's output for the shipped designs; the
ablation (rdip.experiment.studies.ablation) measures its figures the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from rdip.design.file import Design


@dataclass(frozen=True)
class Figures:
    """One design's figures on one seed: whole-tour success rate per level, the benchmark's
    overall score and each axis's score."""

    tours: dict[float, float]
    score: float
    axes: dict[str, float]

    def as_dict(self) -> dict:
        return {
            "tour_success_rate": {f"{k:g}": v for k, v in self.tours.items()},
            "benchmark_score": self.score,
            "axis_scores": self.axes,
        }

    def flat(self) -> dict[str, float]:
        """{figure name: value}, the names the table and the verdict use."""
        out = {f"tours +-{k:g} %": v for k, v in self.tours.items()}
        out["benchmark"] = self.score
        out.update({f"axis {k}": v for k, v in self.axes.items()})
        return out


def figures_of(plan, levels, trials, bench_trials, seed, workers, progress) -> Figures:
    """A planned tour's figures on `seed`: the Monte Carlo tours and the benchmark."""
    from rdip.experiment.studies.montecarlo import run_montecarlo, summarise
    from rdip.experiment.studies.robustness import (
        RobustnessInputs,
        run_robustness,
        transition_schedules,
    )
    from rdip.experiment.studies.robustness_axes import AXES, base_profile
    from rdip.experiment.studies.robustness_score import summarise as score
    from rdip.rig.plant import get_profile

    quiet = lambda _m: None  # noqa: E731
    profile = get_profile("rig")
    x0 = plan.catalogue.transitions[0].x0
    results = run_montecarlo(
        plan.schedule, plan.params, profile, x0, list(levels), trials, seed, workers, quiet
    )
    mc = summarise(results, list(levels), [t.number for t in plan.catalogue], seed)
    schedules = transition_schedules(plan)
    inputs = RobustnessInputs(schedules, plan.params, base_profile(), seed)
    res, unphysical = run_robustness(inputs, AXES, bench_trials, workers, progress=quiet)
    bench = score(AXES, res, unphysical, list(schedules), seed, bench_trials, False)
    fig = Figures(
        {float(p): float(r) for p, r in zip(mc.levels, mc.tour_rates, strict=True)},
        bench.score,
        {a.axis.name: a.sweep.score for a in bench.axes},
    )
    progress(
        f"    seed {seed}: tours "
        + ", ".join(f"+-{k:g} % {v:.3f}" for k, v in fig.tours.items())
        + f"; benchmark {fig.score:.3f}"
    )
    return fig


@dataclass(frozen=True)
class Comparison:
    """Each design's figures on `seed`, and its feedforward's energy [rad^2/s^3]."""

    designs: list[Design]
    figures: list[Figures]
    energy: list[float]
    seed: int
    settings: dict

    def as_dict(self) -> dict:
        return {
            "seed": self.seed,
            "settings": self.settings,
            "designs": [
                {"name": d.name, "design_hash": d.content_hash(), "energy": e, **f.as_dict()}
                for d, f, e in zip(self.designs, self.figures, self.energy, strict=True)
            ],
        }

    def table(self) -> str:
        """Markdown: one row per design: energy, whole tours, benchmark score and axes."""
        names = list(self.figures[0].flat())
        rows = [
            "| design | feedforward energy | "
            + " | ".join(n.replace("axis ", "") for n in names)
            + " |",
            "|---" * (len(names) + 2) + "|",
        ]
        for d, f, e in zip(self.designs, self.figures, self.energy, strict=True):
            v = f.flat()
            rows.append(
                f"| `{d.name}` | {e:.0f} | " + " | ".join(f"{v[n]:.3f}" for n in names) + " |"
            )
        return "\n".join(rows) + "\n"


def compare(
    designs: Sequence[Design],
    plan_for: Callable[[Design], object],
    seed: int = 0,
    levels: Sequence[float] = (5.0, 10.0),
    trials: int = 1000,
    bench_trials: int = 3,
    workers: int = 1,
    progress=print,
) -> Comparison:
    """Every design planned (`plan_for`) and flown on `seed`."""
    figs, energy = [], []
    for d in designs:
        progress(f"design '{d.name}' ({d.content_hash()})")
        plan = plan_for(d)
        energy.append(float(sum(it.stored.energy for it in plan.items)))
        figs.append(figures_of(plan, levels, trials, bench_trials, seed, workers, progress))
    return Comparison(
        list(designs), figs, energy, seed, study_settings(levels, trials, bench_trials)
    )


def study_settings(levels, trials: int, bench_trials: int) -> dict:
    """What a study of designs records of how its figures were measured."""
    return {
        "levels_percent": list(levels),
        "tours_per_level": trials,
        "benchmark_trials": bench_trials,
        "profile": "rig",
    }
