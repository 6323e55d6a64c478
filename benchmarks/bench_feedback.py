"""Benchmark of the feedback side, median of --repeats runs in this process:

  gains       design of all 12 transitions' discrete TVLQR + Kalman tables (build_schedule),
              and the continuous Riccati integration (RK4) of all 12, against the reference
              adaptive DOP853 integration of one transition (the baseline, same process)
  experiment  wall time of the 65 s 'rig' tour (solving excluded) as a multiple of real time
  controller  time per TransitionController.step call [us]
  montecarlo  tours per minute with all cores (rdip.experiment.studies.montecarlo)

Needs the 12 trajectories: it solves them first (or takes them from the cache).

    python benchmarks/bench_feedback.py --repeats 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from rdip.core.params import Params
from rdip.experiment.flight.loop import run_experiment
from rdip.experiment.studies.montecarlo import run_montecarlo
from rdip.feedback.controller import TransitionController
from rdip.feedback.hold import hold_gains
from rdip.feedback.schedule import build_schedule
from rdip.feedback.tracking import continuous_tracking
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.cache import default_cache_dir
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import get_profile, perturbed_params
from rdip.rig.simulated import SimulatedRig


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mc-tours", type=int, default=40)
    args = ap.parse_args()
    params, cat = Params(), load_catalogue()
    items = solve_transitions(
        list(cat), params, SolverSettings(), default_cache_dir(), 2, progress=lambda m: None
    )
    trajs = {it.stored.number: it.stored.knots for it in items}
    profile = get_profile("rig")

    t_sched = median_time(lambda: build_schedule(cat, trajs, params), args.repeats)

    def all_continuous():
        for tr in cat:
            hd = hold_gains(tr.end, params)
            t = np.minimum(np.arange(round(tr.T / 1e-3) + 1) * 1e-3, tr.T)
            continuous_tracking(trajs[tr.number], params, hd.P_c, t)

    t_cont = median_time(all_continuous, max(1, args.repeats // 2))
    tr11 = cat.get(11)
    hd = hold_gains(tr11.end, params)
    t11 = np.minimum(np.arange(2501) * 1e-3, 2.5)
    t_dop = median_time(
        lambda: continuous_tracking(trajs[11], params, hd.P_c, t11, method="dop853"), 1
    )
    t_rk4_11 = median_time(
        lambda: continuous_tracking(trajs[11], params, hd.P_c, t11), args.repeats
    )

    schedule = build_schedule(cat, trajs, params)

    def tour():
        rng = np.random.default_rng(1)
        plant = SimulatedRig(
            perturbed_params(params, profile.mismatch, rng), profile, cat.transitions[0].x0, rng
        )
        run_experiment(schedule, plant, TransitionController(schedule), profile)

    t_tour = median_time(tour, args.repeats)

    ctl = TransitionController(schedule)
    y = cat.transitions[0].x0[:3].copy()
    n = 20000
    t0 = time.perf_counter()
    for k in range(n):
        ctl.step(k, y)
    t_ctl = (time.perf_counter() - t0) / n

    workers = os.cpu_count() or 1
    t0 = time.perf_counter()
    run_montecarlo(
        schedule,
        params,
        profile,
        cat.transitions[0].x0,
        [3.0],
        args.mc_tours,
        0,
        workers,
        progress=lambda m: None,
    )
    t_mc = time.perf_counter() - t0

    print("| measurement | median | note |")
    print("|---|---|---|")
    print(
        f"| discrete TVLQR + Kalman tables, all 12 transitions + 4 holds | {t_sched:.2f} s | "
        f"build_schedule |"
    )
    print(f"| continuous DRE (RK4, 4 steps/ms), all 12 | {t_cont:.2f} s | one core |")
    print(
        f"| continuous DRE, transition 11: RK4 vs DOP853 rtol 1e-10 (baseline) | "
        f"{t_rk4_11:.2f} s vs {t_dop:.2f} s | ratio {t_rk4_11 / t_dop:.2f} |"
    )
    print(f"| 65 s 'rig' tour, solving excluded | {t_tour:.2f} s | {65 / t_tour:.0f}x real time |")
    print(
        f"| controller step | {1e6 * t_ctl:.1f} us | {100 * t_ctl / 1e-3:.1f} % of the 1 ms "
        f"budget |"
    )
    print(
        f"| Monte Carlo, {args.mc_tours} tours on {workers} cores | {t_mc:.1f} s | "
        f"{60 * args.mc_tours / t_mc:.0f} tours/min; 1,000 tours ~ "
        f"{1000 * t_mc / args.mc_tours / 60:.1f} min |"
    )


if __name__ == "__main__":
    main()
