"""Benchmark of the closed loop, median of --repeats runs in this process, on the 65 s 'rig'
tour (seed 1, as `rdip run` flies it; solving excluded):

  loop        real-time factor (tour length / wall time) of the Python loop
              (rdip.experiment.flight.loop.run_experiment: SimulatedRig + TransitionController), of
              the Python loop with the default design's adaptive tracking (its ratio to the
              plain Python loop), of the compiled loop (rdip.experiment.flight.compiled.
              run_experiment_compiled, with the matrix products through numpy's OpenBLAS and
              in the built-in kernel order) and their ratio, and of the compiled loop with
              adaptive tracking (its ratio to the plain compiled loop); each compiled log is
              checked equal to its Python one
  controller  median time of one controller step [us]: TransitionController.step and the
              compiled rdip_ctrl_step (RDIP_SIM build), on the Python flight's readings, the
              adaptive design's too (the default design's own schedule, as `rdip run` builds
              it), and its longest: with 20 ms of latency it was not told of, which its
              latency estimate finds and predicts over

Needs the 12 trajectories: it solves them first (or takes them from the cache).

    python benchmarks/bench_loop.py --repeats 5
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core: tiny products, no threads

import numpy as np

from rdip.core.params import Params
from rdip.design import load_design
from rdip.experiment.flight.compiled import replay_compiled, run_experiment_compiled
from rdip.experiment.flight.kernel_order import kernel_order_matches
from rdip.experiment.flight.loop import run_experiment
from rdip.experiment.tour.run import plan_tour
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import build_schedule
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.cache import default_cache_dir
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import get_profile, perturbed_params
from rdip.rig.simulated import SimulatedRig


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def log_difference(a, b) -> float:
    """The largest |difference| between two ExperimentLogs over every logged signal."""
    return max(
        float(np.abs(getattr(a, f) - getattr(b, f)).max())
        for f in ("y", "x_true", "x_est", "x_ref", "u", "u_actual")
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cache", default=None, help="trajectory cache (default: the user's)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    params, cat = Params(), load_catalogue()
    cache = args.cache or default_cache_dir()
    items = solve_transitions(
        list(cat), params, SolverSettings(), cache, args.workers, progress=lambda m: None
    )
    trajs = {it.stored.number: it.stored.knots for it in items}
    profile = get_profile("rig")
    sch = build_schedule(cat, trajs, params)
    x0 = cat.transitions[0].x0

    def rig():
        rng = np.random.default_rng(1)
        return perturbed_params(params, profile.mismatch, rng), rng

    def python_loop():
        pp, rng = rig()
        ctl = TransitionController(sch, delay_steps=profile.delay_steps)
        return run_experiment(sch, SimulatedRig(pp, profile, x0, rng), ctl, profile)

    def compiled(blas):
        def run():
            pp, rng = rig()
            return run_experiment_compiled(sch, pp, profile, x0, rng, blas=blas)

        return run

    # The default design's own schedule, as `rdip run` builds it (its feedforward choice,
    # gains, estimator, limits and latency estimate: the one owner, plan_tour).
    design = load_design("adaptive")
    sch_adaptive = plan_tour(
        params, cat, SolverSettings(), cache, args.workers, quantised=True,
        continuous_gains=False, progress=lambda m: None, design=design,
    ).schedule  # fmt: skip

    def python_adaptive():
        pp, rng = rig()
        ctl = TransitionController(sch_adaptive, delay_steps=profile.delay_steps)
        return run_experiment(sch_adaptive, SimulatedRig(pp, profile, x0, rng), ctl, profile)

    def compiled_adaptive():
        pp, rng = rig()
        return run_experiment_compiled(sch_adaptive, pp, profile, x0, rng)

    compiled(True)()  # build the library (cached on disk) outside the timing
    t_py, log_py = median_time(python_loop, args.repeats)
    t_ad, log_ad = median_time(python_adaptive, args.repeats)
    dur = sch.duration
    print(f"tour: {dur:g} s, {sch.n_steps} steps; median of {args.repeats} runs")
    print(f"Python loop      {t_py:8.3f} s  {dur / t_py:8.1f} x real time")
    print(
        f"Python loop, adaptive design {t_ad:8.3f} s  {dur / t_ad:8.1f} x real time  "
        f"({t_ad / t_py:.2f} x the plain Python loop's time)"
    )
    # Without numpy's BLAS the C sums in an emulated kernel order, which this numpy may not
    # use (rdip.experiment.flight.kernel_order): then that flight parts from the Python one.
    other_order = "" if kernel_order_matches() else ", numpy sums in another order here"
    for blas, name in ((True, "numpy OpenBLAS"), (False, "kernel order")):
        t_c, log_c = median_time(compiled(blas), args.repeats)
        diff = log_difference(log_c, log_py)
        print(
            f"compiled ({name:14s}) {t_c:8.3f} s  {dur / t_c:8.1f} x real time  "
            f"({t_py / t_c:.0f} x the Python loop; max |log difference| {diff:.3g}"
            f"{'' if blas else other_order})"
        )
        if blas:
            t_plain = t_c
    t_ca, log_ca = median_time(compiled_adaptive, args.repeats)
    diff = log_difference(log_ca, log_ad)
    print(
        f"compiled, adaptive design   {t_ca:8.3f} s  {dur / t_ca:8.1f} x real time  "
        f"({t_ca / t_plain:.2f} x the plain compiled loop's time, {t_ad / t_ca:.0f} x faster "
        f"than its Python loop; max |log difference| {diff:.3g})"
    )

    ctl = TransitionController(sch, delay_steps=profile.delay_steps)
    ns = np.empty(sch.n_steps, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(sch.n_steps):
        t0 = clock()
        ctl.step(k, log_py.y[k])
        ns[k] = clock() - t0
    print(
        f"controller step: Python {np.median(ns) / 1e3:.2f} us (p99 {np.percentile(ns, 99) / 1e3:.1f})"
    )
    for blas, name in ((True, "numpy OpenBLAS"), (False, "kernel order")):
        u, ns_c = replay_compiled(sch, log_py.y, blas=blas)
        assert np.array_equal(u, log_py.u) or not (blas or kernel_order_matches())
        print(
            f"controller step: compiled ({name}) {np.median(ns_c) / 1e3:.3f} us "
            f"(p99 {np.percentile(ns_c, 99) / 1e3:.2f}; incl. ~0.02 us of clock reads)"
        )

    def adaptive_step(what: str, log) -> None:
        """Replay `log`'s readings through the compiled default design's controller alone."""
        u, ns_c = replay_compiled(sch_adaptive, log.y)
        assert np.array_equal(u, log.u)
        print(
            f"controller step: compiled, adaptive design{what} "
            f"{np.median(ns_c) / 1e3:.3f} us (p99 {np.percentile(ns_c, 99) / 1e3:.2f}; max "
            f"{ns_c.max() / 1e3:.1f})"
        )

    adaptive_step(" (numpy OpenBLAS)", log_ad)
    # Its longest step: 20 ms of latency the controller is not told of, which its estimate
    # finds, so that it predicts over 17 more samples every step.
    late = dataclasses.replace(profile, extra_delay_steps=20)
    pp, rng = rig()
    adaptive_step(
        ", 20 ms of unknown latency", run_experiment_compiled(sch_adaptive, pp, late, x0, rng)
    )


if __name__ == "__main__":
    main()
