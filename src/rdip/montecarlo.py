"""Robustness: many seeded tours with the physical parameters of the simulated rig drawn
uniformly within +-P % of nominal, the controller designed once for the nominal model.

Trial i at level P draws from numpy.random.default_rng([seed, round(P * 1000), i]): the result
of any trial is reproducible on its own, whatever the number of workers.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from rdip.controller import TransitionController
from rdip.experiment import run_experiment, transition_metrics
from rdip.params import Params
from rdip.plant import PlantProfile, perturbed_params
from rdip.plants import make_plant
from rdip.schedule import Schedule

_STATE: dict = {}


@dataclass(frozen=True)
class TrialResult:
    level: float
    trial: int
    success: np.ndarray  # (n_transitions,) bool
    fault: str | None
    max_error: np.ndarray  # (n_transitions,) last-second error [rad]


def _init(schedule, params, profile, x0, seed, plant="builtin"):
    _STATE.update(schedule=schedule, params=params, profile=profile, x0=x0, seed=seed, plant=plant)


def _trial(job) -> TrialResult:
    level, i = job
    s = _STATE
    rng = np.random.default_rng([s["seed"], int(round(level * 1000)), i])
    plant_params = perturbed_params(s["params"], level / 100.0, rng)
    profile = replace(s["profile"], mismatch=level / 100.0)
    plant = make_plant(s["plant"], plant_params, profile, s["x0"], rng)
    ctl = TransitionController(s["schedule"], delay_steps=profile.delay_steps)
    log = run_experiment(s["schedule"], plant, ctl, profile)
    m = transition_metrics(log, s["schedule"])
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
) -> list[TrialResult]:
    """All trials of all levels; results sorted by (level, trial)."""
    jobs = [(p, i) for p in levels for i in range(trials)]
    results = []
    t0 = time.perf_counter()
    step = max(1, len(jobs) // 20)
    if workers <= 1:
        _init(schedule, params, profile, x0, seed, plant)
        it = map(_trial, jobs)
        for n, r in enumerate(it, 1):
            results.append(r)
            if n % step == 0 or n == len(jobs):
                progress(_progress_line(n, len(jobs), t0))
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        with ProcessPoolExecutor(
            workers,
            mp_context=ctx,
            initializer=_init,
            initargs=(schedule, params, profile, x0, seed, plant),
        ) as pool:
            for n, r in enumerate(pool.map(_trial, jobs, chunksize=4), 1):
                results.append(r)
                if n % step == 0 or n == len(jobs):
                    progress(_progress_line(n, len(jobs), t0))
    return sorted(results, key=lambda r: (r.level, r.trial))


def _progress_line(n: int, total: int, t0: float) -> str:
    el = time.perf_counter() - t0
    eta = el / n * (total - n)
    return f"  {n}/{total} tours ({100 * n / total:.0f} %), {el:.0f} s elapsed, ~{eta:.0f} s left"


def success_rates(results: list[TrialResult], levels: list[float]) -> np.ndarray:
    """(n_levels, n_transitions) fraction of trials in which each transition succeeded."""
    return np.array([np.mean([r.success for r in results if r.level == p], axis=0) for p in levels])


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)
