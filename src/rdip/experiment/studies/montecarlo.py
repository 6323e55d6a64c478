"""Robustness: many seeded tours with the physical parameters of the simulated rig drawn
uniformly within +-P % of nominal, the controller designed once for the nominal model.

Trial i at level P draws from numpy.random.default_rng([seed, round(P * 1000), i]): the result
of any trial is reproducible on its own, whatever the number of workers or the executor
(rdip.experiment.studies.executors: a local process pool, serial, or Dask; docs/reference/scaling.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from rdip.core.params import Params
from rdip.experiment.flight.compiled import choose_loop
from rdip.experiment.flight.fly import fly
from rdip.experiment.flight.loop import transition_metrics
from rdip.experiment.studies.executors import Scheduler, parse_scheduler, run_jobs
from rdip.feedback.schedule import Schedule
from rdip.rig.plant import PlantProfile, perturbed_params

_STATE: dict = {}


@dataclass(frozen=True)
class TrialResult:
    level: float
    trial: int
    success: np.ndarray  # (n_transitions,) bool
    fault: str | None
    max_error: np.ndarray  # (n_transitions,) last-second error [rad]


@dataclass(frozen=True)
class TrialInputs:
    """What every trial reads, sent once to each worker (the schedule's 1 kHz tables: ~20 MB
    for the paper's 65 s tour). x0: (7,) start state."""

    schedule: Schedule
    params: Params
    profile: PlantProfile
    x0: np.ndarray
    seed: int
    plant: str = "builtin"
    loop: str = "auto"  # rdip.experiment.tour.run.choose_loop: the same figures either way


def _trial(s: TrialInputs, job: tuple[float, int]) -> TrialResult:
    """Trial `job` = (level [%], index): its figures depend on `s` and `job` alone."""
    level, i = job
    rng = np.random.default_rng([s.seed, int(round(level * 1000)), i])
    plant_params = perturbed_params(s.params, level / 100.0, rng)
    profile = replace(s.profile, mismatch=level / 100.0)
    log = fly(s.schedule, plant_params, profile, s.x0, rng, None, s.plant, s.loop)
    m = transition_metrics(log, s.schedule)
    return TrialResult(
        level,
        i,
        np.array([x["success"] for x in m]),
        log.fault_reason,
        np.array([x["last_second_max_error_rad"] for x in m]),
    )


def run_montecarlo(
    schedule: Schedule,
    params: Params,
    profile: PlantProfile,
    x0: np.ndarray,
    levels: list[float],
    trials: int,
    seed: int,
    workers: int,
    progress=print,
    plant: str = "builtin",
    scheduler: str | Scheduler = "local",
    loop: str = "auto",
) -> list[TrialResult]:
    """All trials of all levels; results sorted by (level, trial). `scheduler`: where they run
    (rdip.experiment.studies.executors: local, serial, local-dask or a Dask scheduler's address), the
    same results on each. `loop`: 'auto', 'compiled' or 'python' (rdip.experiment.tour.run)."""
    if isinstance(scheduler, str):
        scheduler = parse_scheduler(scheduler)
    jobs = [(p, i) for p in levels for i in range(trials)]
    choose_loop(loop, plant, schedule)  # a bad choice fails here, not on every worker
    inputs = TrialInputs(schedule, params, profile, x0, seed, plant, loop)

    def describe(job) -> str:
        return f"trial {job[1]} at +-{job[0]:g} % (seed {seed})"

    # _trial looked up here, not bound at import: the tests replace it with one that fails
    results = run_jobs(_trial, inputs, jobs, scheduler, workers, describe, progress)
    return sorted(results, key=lambda r: (r.level, r.trial))


def success_rates(results: list[TrialResult], levels: list[float]) -> np.ndarray:
    """(n_levels, n_transitions) fraction of trials in which each transition succeeded."""
    return np.array([np.mean([r.success for r in results if r.level == p], axis=0) for p in levels])


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class MonteCarloStudy:
    """The verdict of a study. rates: (n_levels, n_transitions) success fraction per
    transition; tour_rates: (n_levels,) fraction of whole tours with every transition
    succeeding; `first_level_below` the first level [%] at which some transition's rate is
    below `threshold`, or None."""

    trials: int
    levels: list[float]
    transitions: list[int]
    rates: np.ndarray
    tour_rates: np.ndarray
    seed: int
    threshold: float = 0.95
    design: dict | None = None  # the design flown (rdip.design.Design.as_dict), with its hash

    @property
    def first_level_below(self) -> float | None:
        below = [
            p for p, r in zip(self.levels, self.rates, strict=True) if r.min() < self.threshold
        ]
        return below[0] if below else None

    @property
    def first_tour_level_below(self) -> float | None:
        """The first level [%] at which the whole-tour success rate is below `threshold`."""
        below = [p for p, r in zip(self.levels, self.tour_rates, strict=True) if r < self.threshold]
        return below[0] if below else None

    def verdict(self) -> str:
        pct = f"{100 * self.threshold:g} %"
        level, tour = self.first_level_below, self.first_tour_level_below
        if level is None:
            return f"no transition dropped below {pct} at the levels tried"
        text = f"first level where a transition drops below {pct}: +-{level:g} %"
        if tour is None:
            return text + f"; whole tours stayed at or above {pct} at every level tried"
        return text + f"; where whole tours drop below {pct}: +-{tour:g} %"


def summarise(
    results: list[TrialResult],
    levels: list[float],
    transitions: list[int],
    seed: int,
    design=None,
) -> MonteCarloStudy:
    """The study's success rates and verdict from its trials; `design` the Design flown."""
    tours = np.array([np.mean([r.success.all() for r in results if r.level == p]) for p in levels])
    trials = sum(1 for r in results if r.level == levels[0])
    doc = None if design is None else {**design.as_dict(), "hash": design.content_hash()}
    return MonteCarloStudy(
        trials,
        list(levels),
        list(transitions),
        success_rates(results, levels),
        tours,
        seed,
        design=doc,
    )


def montecarlo_table(study: MonteCarloStudy) -> str:
    """Success rate [%] per transition and of whole tours, one row per level."""
    from rdip.core.textable import format_table

    rows = [
        [f"+-{p:g} %"]
        + [f"{100 * r:.1f}" for r in study.rates[i]]
        + [f"{100 * study.tour_rates[i]:.1f}"]
        for i, p in enumerate(study.levels)
    ]
    return format_table(
        ["perturbation"] + [str(n) for n in study.transitions] + ["whole tour"], rows
    )


def write_montecarlo(
    out,
    study: MonteCarloStudy,
    results: list[TrialResult],
    params,
    profile,
    force: bool = False,
    cache_dir=None,
) -> list[str]:
    """Write the study (table, JSON, per-trial CSV, heat map; rdip.experiment.records.montecarlo)
    to the folder `out`, or beside the files of a run folder (its report is rebuilt); returns
    the names written."""
    from rdip.experiment.records.montecarlo import write_montecarlo as write
    from rdip.experiment.report.page import write_folder_report
    from rdip.viz.experiment import figure_montecarlo
    from rdip.viz.feedforward import save_figure

    def figure(path):
        save_figure(figure_montecarlo(study.levels, study.rates), path)

    text = montecarlo_table(study) + "\n" + study.verdict() + "\n"
    return write(
        out, study, results, params, profile, text, figure, force, cache_dir, write_folder_report
    )
