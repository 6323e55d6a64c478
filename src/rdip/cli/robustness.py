"""`rdip robustness`: the per-axis robustness benchmark (docs/reference/robustness.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_design,
    add_force,
    add_params,
    add_scheduler,
    add_solver_options,
    command,
    load_design_arg,
    protected_caches,
    say,
    seed_int,
    seeds_int,
    solve_inputs,
)

DEFAULT_TRIALS = 3  # seeds per level on the random axes (noise, pushes)


def cmd_robustness(args) -> int:
    """robustness benchmark: every transition alone, one imperfection at a time

    Fly each transition of the catalogue on its own (a hold, the transition, the hold to the
    end of its cycle) on the rig without parameter mismatch, with one thing changed at a time:
    each physical parameter alone (+-25 %), an unknown command delay, encoder noise, actuator
    lag, actuator gain, Coulomb friction in the pendulum joints, pushes on the pendulums. Print
    each axis's score (mean success over its levels and transitions) and tolerance, and the
    overall score (the mean over the axes); write robustness.json, .csv, .txt and figures to
    --out, a new folder or a run folder of the same parameters (the benchmark is added and its
    report.html rebuilt).
    """
    from rdip.experiment.records.robustness import check_robustness_out
    from rdip.experiment.studies.montecarlo import default_workers
    from rdip.experiment.studies.robustness import (
        RobustnessInputs,
        benchmark_settings,
        run_robustness,
        transition_schedules,
    )
    from rdip.experiment.studies.robustness_axes import base_profile, quick_axis
    from rdip.experiment.studies.robustness_score import (
        robustness_table,
        summarise,
        write_benchmark,
    )

    axes = [quick_axis(a) for a in args.axes] if args.quick else list(args.axes)
    trials = args.trials or (1 if args.quick else DEFAULT_TRIALS)
    inp = solve_inputs(args, default_workers=default_workers)
    out = Path(args.out) if args.out else None
    if out is not None:  # before any flight: a bad --out fails now, not after the benchmark
        check_robustness_out(out, inp.params, args.force, protected_caches(args), _inputs(args))
    from rdip.cli.tour import tour_plan_for
    from rdip.rig.plant import get_profile

    # the rig profile's sensors: quantised encoders, no noise (the benchmark's nominal rig)
    plan = tour_plan_for(inp, load_design_arg(args), get_profile("rig"))
    schedules = transition_schedules(plan)
    profile = base_profile()
    say(
        f"robustness: {len(schedules)} transitions x {len(axes)} axes "
        f"({', '.join(a.name for a in axes)}), {trials} trial(s) per level on the random axes, "
        f"seed {args.seed}, design '{plan.design.name}', "
        f"{args.scheduler.describe(inp.workers)}"
    )
    inputs = RobustnessInputs(schedules, inp.params, profile, args.seed)
    results, unphysical = run_robustness(
        inputs, axes, trials, inp.workers, args.scheduler, progress=say
    )
    study = summarise(axes, results, unphysical, list(schedules), args.seed, trials, args.quick)
    text = robustness_table(study)
    print(text, end="")
    if out is not None:
        written = write_benchmark(
            out,
            study,
            results,
            inp.params,
            profile,
            benchmark_settings(schedules, plan.design),
            args.force,
            protected_caches(args),
        )
        print(f"wrote {', '.join(written)} to {out}")
    return 0


def _inputs(args) -> tuple:
    """The files the command reads, which its --out must not replace or hold."""
    return (args.params, args.catalogue, args.design)


def axes_arg(text: str) -> list:
    """argparse `type=` of --axes: comma-separated axis names, each once."""
    from rdip.core.errors import RdipError
    from rdip.experiment.studies.robustness_axes import AXES, get_axis

    names = [n.strip() for n in text.split(",")]
    try:
        chosen = {get_axis(n).name for n in names}
    except RdipError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return [a for a in AXES if a.name in chosen]  # the benchmark's order


def register(sub) -> None:
    from rdip.experiment.studies.robustness_axes import AXES, AXIS_NAMES

    p = command(sub, "robustness", cmd_robustness)
    add_params(p)
    add_design(p)
    add_catalogue(p)
    p.add_argument(
        "--axes",
        type=axes_arg,
        default=list(AXES),
        metavar="A,B",
        help=f"the axes to run, comma-separated (default all: {','.join(AXIS_NAMES)}); the "
        "overall score is then the mean over these",
    )
    p.add_argument(
        "--trials",
        type=seeds_int,
        default=None,
        help=f"seeds per level on the random axes, noise and pushes (default {DEFAULT_TRIALS}; "
        "1 with --quick)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="three levels per axis (its lowest, nominal and highest) and one trial: a smoke "
        "test, not a benchmark",
    )
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the random axes (default 0)")
    add_scheduler(p, "flights")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="benchmark folder (new, empty or an unchanged earlier benchmark, else --force), or "
        "an unchanged run folder of the same parameters to add the benchmark to",
    )
    add_force(p)
    add_solver_options(p, hidden=True)
