"""`rdip run` and `rdip montecarlo`: fly the tour of a catalogue on a simulated rig, once or
many times with perturbed parameters."""

from __future__ import annotations

from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_design,
    add_force,
    add_params,
    add_plant,
    add_run_out,
    add_scheduler,
    add_solver_options,
    command,
    load_design_arg,
    percentage,
    protected_caches,
    say,
    seed_int,
    solve_inputs,
    trials_int,
)


def cmd_run(args) -> int:
    """the full experiment: every transition of the catalogue on the simulated rig

    Solve (or take from the cache) the catalogue's trajectories, design the hold LQR and TVLQR
    gains, fly the whole tour at 1 kHz on the simulated rig and write the complete run
    record to --out (the 1 kHz experiment log, summary, figures 10 and 11, trajectories,
    gains, hold gains, parameters, the HTML report). Exit code 1 if a transition fails.
    """
    from rdip.core.guards import check_output_folder
    from rdip.experiment.records import layout as rf
    from rdip.experiment.tour.run import run_tour, summary_text, write_run
    from rdip.rig.plant import get_profile

    profile = get_profile(args.profile)
    inp = solve_inputs(args)
    design = load_design_arg(args)
    params, cat = inp.params, inp.catalogue
    out = Path(args.out)  # checked before the tour: a bad --out fails now, not after it
    check_output_folder(out, rf.KIND, args.force, protected_caches(args), _inputs(args))
    say(
        f"rdip run: {len(cat)} transitions, profile '{profile.name}', seed {args.seed}, "
        f"parameters {params.content_hash()}, design '{design.name}' ({design.content_hash()})"
    )
    res = run_tour(
        params,
        cat,
        profile,
        args.seed,
        inp.settings,
        inp.cache,
        inp.workers,
        continuous_gains=not args.no_continuous_gains,
        progress=say,
        plant_kind=args.plant,
        loop=args.loop,
        design=design,
    )
    write_run(out, res, args.force, inp.cache)
    print(summary_text(res))
    names = (rf.EXPERIMENT, rf.SUMMARY, rf.FIGURE_TOUR, rf.FIGURE_GAINS, rf.HOLDS, rf.REPORT)
    print(f"wrote the run record to {out} ({', '.join(names)}, trajectories, gains, parameters)")
    return 0 if res.success else 1


def cmd_montecarlo(args) -> int:
    """robustness: seeded tours with perturbed parameters

    Run N seeded tours per perturbation level with every physical parameter of the simulated rig
    drawn uniformly within +-P %, rig sensors and delay on; print and write the success rate
    per transition (table, JSON, per-trial CSV, heat map). --out may be a run folder of the
    same parameters: the study is added to it and its HTML report rebuilt.
    """
    from rdip.experiment.records.montecarlo import check_montecarlo_out
    from rdip.experiment.studies.montecarlo import (
        default_workers,
        montecarlo_table,
        run_montecarlo,
        summarise,
        write_montecarlo,
    )
    from rdip.rig.plant import get_profile

    profile = get_profile("rig")
    inp = solve_inputs(args, default_workers=default_workers)
    design = load_design_arg(args)
    params, cat, workers = inp.params, inp.catalogue, inp.workers
    if args.out:  # before any trial: a bad --out fails now, not after the study
        check_montecarlo_out(
            Path(args.out), params, args.force, protected_caches(args), _inputs(args)
        )
    schedule = tour_plan_for(inp, design, profile).schedule
    levels = sorted(set(args.perturb))
    say(
        f"Monte Carlo: {args.trials} tours x {len(levels)} level(s) (+-{levels} %), rig "
        f"sensors and delay, design '{design.name}' ({design.content_hash()}), seed "
        f"{args.seed}, {args.scheduler.describe(workers)}"
    )
    results = run_montecarlo(
        schedule,
        params,
        profile,
        cat.transitions[0].x0,
        levels,
        args.trials,
        args.seed,
        workers,
        progress=say,
        plant=args.plant,
        loop=args.loop,
        scheduler=args.scheduler,
    )
    study = summarise(results, levels, [t.number for t in cat], args.seed, design)
    table = montecarlo_table(study)
    print(f"success rate [%] per transition, {args.trials} tours per level")
    print(table)
    print(study.verdict())
    if args.out:
        written = write_montecarlo(
            Path(args.out), study, results, params, profile, args.force, protected_caches(args)
        )
        print(f"wrote {', '.join(written)} to {args.out}")
    return 0


def tour_plan_for(inp, design, profile, progress=say):
    """The tour's plan (TourPlan: trajectories, gains, 1 kHz schedule) as `design` makes it
    for a rig of `profile`'s sensors: the one way `montecarlo` and `tune` build what they fly
    (`rdip run` through run_tour)."""
    from rdip.experiment.tour.plan import plan_tour

    return plan_tour(
        inp.params,
        inp.catalogue,
        inp.settings,
        inp.cache,
        inp.workers,
        quantised=profile.quantise,
        noise_std=profile.noise_std,
        continuous_gains=False,
        progress=progress,
        design=design,
    )


def _inputs(args) -> tuple:
    """The files the command reads, which its --out must not replace or hold."""
    return (args.params, args.catalogue, getattr(args, "design", None))


def _add_loop(p) -> None:
    from rdip.experiment.flight.compiled import LOOPS

    p.add_argument(
        "--loop",
        default="auto",
        choices=LOOPS,
        help="the 1 kHz loop: compiled (one native call, built-in plant, needs a C compiler) "
        "or python (the reference; the same log); auto: compiled where it can be",
    )


def register(sub) -> None:
    from rdip.rig.plant import PROFILES

    profiles = tuple(PROFILES)
    p = command(sub, "run", cmd_run)
    add_params(p)
    add_catalogue(p)
    add_design(p)
    add_run_out(p)
    # No argparse `choices`: an unknown profile is the one-line error of get_profile.
    p.add_argument(
        "--profile",
        default="rig",
        metavar="{" + ",".join(profiles) + "}",
        help="plant profile (default rig: quantised encoders, delay, lag, mismatch)",
    )
    p.add_argument(
        "--seed", type=seed_int, default=1, help="seed of the plant's parameter mismatch"
    )
    p.add_argument(
        "--no-continuous-gains",
        action="store_true",
        help="skip the continuous Riccati integration (used only for comparison)",
    )
    add_solver_options(p, hidden=True)
    add_plant(p)
    _add_loop(p)

    p = command(sub, "montecarlo", cmd_montecarlo)
    add_params(p)
    add_catalogue(p)
    add_design(p)
    p.add_argument("--trials", type=trials_int, default=100, help="tours per level (default 100)")
    p.add_argument(
        "--perturb",
        type=percentage,
        nargs="+",
        default=[5.0],
        metavar="P",
        help="perturbation level(s) in percent (default 5)",
    )
    p.add_argument("--seed", type=seed_int, default=0)
    add_scheduler(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        help="study folder (new, empty or an unchanged earlier study, else --force), or an "
        "unchanged run folder of the same parameters to add the study to",
    )
    add_force(p)
    add_solver_options(p, hidden=True)
    add_plant(p)
    _add_loop(p)
