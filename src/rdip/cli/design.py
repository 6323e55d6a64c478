"""`rdip tune` (choose a design's weights by Monte Carlo tours, and optionally the robustness
benchmark, on tuning seeds) and
`rdip design` (show a design, or write it as a file to edit)."""

from __future__ import annotations

from rdip.cli.common import (
    add_catalogue,
    add_design,
    add_force,
    add_params,
    add_solver_options,
    check_out_file,
    command,
    load_design_arg,
    percentage,
    positive_int,
    real,
    say,
    seed_int,
    seeds_int,
    solve_inputs,
    trials_int,
)

TUNING_SEED = 1000  # disjoint from the evaluation seed 0 of `rdip montecarlo` and the docs


def cmd_tune(args) -> int:
    """tune a design's weights by seeded Monte Carlo tours and the robustness benchmark (tuning
    seeds, not evaluation ones)

    From --design (default: the default design), scale each knob (--knobs; default all: the
    tracking and hold weights, terminal weight, estimator noises and bound, command and drive
    limits) up and down in turn and keep a change when the score rises by more than
    --min-gain. The score is the mean whole-tour success rate over --perturb levels, --trials
    tours per level on --seed (default 1000, disjoint from the evaluation seed 0); with
    --benchmark, the mean of that and `rdip robustness`'s overall score on the same seed.
    Writes the tuned design to --out with its provenance (base, seeds, levels, score, every
    evaluation).
    """
    from rdip.cli.tour import tour_plan_for
    from rdip.design.tune import KNOBS, tune
    from rdip.experiment.studies.montecarlo import default_workers, run_montecarlo, summarise
    from rdip.rig.plant import get_profile

    if args.seed == 0:
        say("warning: --seed 0 is the evaluation seed; figures tuned on it are not honest")
    knobs = KNOBS if args.knobs is None else args.knobs
    out = check_out_file(args.out, args, (args.params, args.catalogue, args.design))
    base = load_design_arg(args)
    inp = solve_inputs(args, default_workers=default_workers)
    profile = get_profile("rig")
    levels = sorted(set(args.perturb))
    x0 = inp.catalogue.transitions[0].x0
    quiet = lambda _m: None  # noqa: E731

    def evaluate(design):
        # One design of the tour for both: the benchmark's schedules are the tour's (quantised
        # encoders, no noise: the rig profile's sensors).
        tour = tour_plan_for(inp, design, profile, progress=quiet)
        results = run_montecarlo(
            tour.schedule,
            inp.params,
            profile,
            x0,
            levels,
            args.trials,
            args.seed,
            inp.workers,
            progress=quiet,
        )
        study = summarise(results, levels, [t.number for t in inp.catalogue], args.seed)
        return tuple(study.tour_rates), (benchmark(tour) if args.benchmark else None)

    def benchmark(tour) -> float:
        from rdip.experiment.studies.robustness import (
            RobustnessInputs,
            run_robustness,
            transition_schedules,
        )
        from rdip.experiment.studies.robustness_axes import AXES, base_profile
        from rdip.experiment.studies.robustness_score import summarise as score_benchmark

        schedules = transition_schedules(tour)
        inputs = RobustnessInputs(schedules, inp.params, base_profile(), args.seed)
        results, unphysical = run_robustness(
            inputs, AXES, args.benchmark_trials, inp.workers, progress=quiet
        )
        return score_benchmark(
            AXES, results, unphysical, list(schedules), args.seed, args.benchmark_trials, False
        ).score

    bench = (
        f" and the robustness benchmark ({args.benchmark_trials} trial(s) per random level)"
        if args.benchmark
        else ""
    )
    say(
        f"rdip tune: from design '{base.name}', {args.trials} tours x +-{levels} %{bench}, "
        f"tuning seed {args.seed}, {len(knobs)} knobs, {inp.workers} workers"
    )
    caps = {"controller.drive_limit": profile.accel_limit}  # no more than the rig's drive gives
    best, history = tune(
        base,
        evaluate,
        rounds=args.rounds,
        min_gain=args.min_gain,
        knobs=knobs,
        caps=caps,
        progress=say,
    )
    name = args.name or f"{base.name}-tuned"
    tuned = best.renamed(name, f"tuned by rdip tune from '{base.name}'")
    best_ev = next(e for e in history if e.design == best)  # the kept design's own evaluation
    provenance = {
        "tuned_from": base.name,
        "tuned_from_hash": base.content_hash(),
        "tuning_seed": args.seed,
        "tuning_levels_percent": levels,
        "tuning_trials_per_level": args.trials,
        "objective": "mean of the whole-tour rate and the benchmark score"
        if args.benchmark
        else "whole-tour rate",
        "score": best_ev.score,
        "base_score": history[0].score,
        "evaluations": [e.as_dict() for e in history],
    }
    if args.benchmark:
        provenance["benchmark_trials"] = args.benchmark_trials
    tuned.to_toml(out, provenance)
    what = "score (tours and benchmark)" if args.benchmark else "mean whole-tour success"
    print(
        f"tuned design '{name}' ({tuned.content_hash()}): {what} "
        f"{history[0].score:.3f} -> {provenance['score']:.3f} on the tuning seeds "
        f"({len(history)} evaluations, best {max(e.score for e in history):.3f}; a change is "
        f"kept above +{args.min_gain:g}); wrote {out}"
    )
    return 0


def cmd_design(args) -> int:
    """show a design (a name or a file), or write it as a design file to edit (--out)

    The file lists every field with its meaning, unit and accepted values; --fields prints the
    schema itself as a table (the reference of docs/reference/design.md).
    """
    if args.fields:
        from rdip.design.schema import fields_table

        print(fields_table(), end="")
        return 0
    design = load_design_arg(args)
    if args.out:
        out = check_out_file(args.out, args, (args.design,))
        design.to_toml(out)
        print(f"wrote design '{design.name}' ({design.content_hash()}) to {out}")
        return 0
    print(design.to_toml_text(), end="")
    return 0


def cmd_ablation(args) -> int:
    """each mechanism of a design switched off alone, and what that costs (evaluation seed)

    For the design (--design; default: the default design) and each of its mechanisms switched
    off alone (its fields at their off values, as --set does), fly --trials whole tours per
    --perturb level (rdip montecarlo) and the robustness benchmark (rdip robustness) on the
    first of --seeds; the design itself on every one of --seeds, whose spread is the noise. A
    mechanism earns its place when removing it costs more than that noise on at least one
    figure. Prints the table of docs/reference/design.md#ablation; writes ablation.json and ablation.md
    to --out.
    """
    from rdip.experiment.records.design_studies import ABLATION
    from rdip.experiment.studies.ablation import MECHANISMS, run_ablation

    design = load_design_arg(args)
    chosen = [m for m in MECHANISMS if args.mechanisms is None or m.name in args.mechanisms]

    def run(plan_for, levels, workers):
        return run_ablation(
            design, plan_for, chosen, args.seeds, levels, args.trials, args.benchmark_trials,
            workers, progress=say,
        )  # fmt: skip

    study = _design_study(args, ABLATION, args.seeds, run)
    kept = [m for m in study.without if not study.earns_its_place(m)]
    print(
        "every mechanism earns its place"
        if not kept
        else f"removing {', '.join(kept)} costs less than the seed-to-seed noise on every figure"
    )
    return 0


def cmd_compare(args) -> int:
    """designs side by side on the evaluation seed: whole tours, the benchmark, the energy

    For each of --designs (names or files; default the shipped ones), fly --trials whole tours
    per --perturb level (rdip montecarlo) and the robustness benchmark (rdip robustness) on
    --seed (default 0, the evaluation seed), and sum its feedforward's energy. Prints the
    table (the README's results); writes compare.json and compare.md to --out.
    """
    from rdip.design import design_names, load_design
    from rdip.experiment.records.design_studies import COMPARE
    from rdip.experiment.studies.compare import compare

    designs = [load_design(n) for n in (args.designs or design_names())]

    def run(plan_for, levels, workers):
        return compare(
            designs, plan_for, args.seed, levels, args.trials, args.benchmark_trials, workers,
            progress=say,
        )  # fmt: skip

    _design_study(args, COMPARE, [args.seed], run)
    return 0


def _design_study(args, kind: str, seeds, run):
    """What `rdip ablation` and `rdip compare` share: --out checked before any flight, a
    warning on the tuning seed, the plan of each design, the table printed and written."""
    from rdip.cli.tour import tour_plan_for
    from rdip.core.guards import check_output_folder
    from rdip.experiment.records.design_studies import files, write_design_study
    from rdip.experiment.studies.montecarlo import default_workers
    from rdip.rig.plant import get_profile

    if args.out:  # before any flight: a bad --out fails now, not after an hour
        check_output_folder(args.out, kind, args.force, None, (args.params, args.catalogue))
    if TUNING_SEED in seeds:
        say(
            f"warning: seed {TUNING_SEED} is the tuning seed; figures measured on it are not honest"
        )
    inp = solve_inputs(args, default_workers=default_workers)
    profile = get_profile("rig")
    study = run(
        lambda d: tour_plan_for(inp, d, profile, progress=lambda _m: None),
        sorted(set(args.perturb)),
        inp.workers,
    )
    print(study.table(), end="")
    if args.out:
        write_design_study(args.out, kind, study, args.force)
        print(f"wrote {' and '.join(files(kind))} to {args.out}")
    return study


def _add_study_options(p, trials: int) -> None:
    """The options `rdip ablation` and `rdip compare` share."""
    add_params(p)
    add_catalogue(p)
    p.add_argument("--out", metavar="DIR", help="write the study's JSON and Markdown table here")
    add_force(p, "folder")
    p.add_argument(
        "--trials", type=trials_int, default=trials, help=f"tours per level (default {trials})"
    )
    p.add_argument(
        "--perturb", type=percentage, nargs="+", default=[5.0, 10.0], metavar="P",
        help="the tours' perturbation levels in percent (default 5 10)",
    )  # fmt: skip
    p.add_argument(
        "--benchmark-trials", type=seeds_int, default=3,
        help="seeds per level on the benchmark's random axes (default 3, as rdip robustness)",
    )  # fmt: skip
    add_solver_options(p, hidden=True)


def knob_list(text: str):
    """--knobs: comma-separated names of rdip.design.tune.KNOB_NAMES -> the knobs."""
    import argparse

    from rdip.design.fields import DesignError
    from rdip.design.tune import knobs_named

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError("no knob given")
    try:
        return knobs_named(names)
    except DesignError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def register(sub) -> None:
    from rdip.design.names import design_names
    from rdip.design.tune import KNOB_NAMES

    p = command(sub, "tune", cmd_tune)
    add_params(p)
    add_catalogue(p)
    add_design(p)
    p.add_argument("--out", metavar="FILE", required=True, help="the tuned design file to write")
    add_force(p, "file")
    p.add_argument("--name", help="name of the tuned design (default: BASE-tuned)")
    p.add_argument("--trials", type=trials_int, default=200, help="tours per level (default 200)")
    p.add_argument(
        "--perturb",
        type=percentage,
        nargs="+",
        default=[5.0, 10.0],
        metavar="P",
        help="tuning levels in percent (default 5 10)",
    )
    p.add_argument(
        "--seed",
        type=seed_int,
        default=TUNING_SEED,
        help=f"tuning seed (default {TUNING_SEED}; 0 is the evaluation seed)",
    )
    p.add_argument(
        "--rounds", type=positive_int, default=2, help="search rounds over all knobs (default 2)"
    )
    p.add_argument(
        "--knobs",
        type=knob_list,
        metavar="K,K",
        help="the knobs to search, comma-separated (default all: "
        + ", ".join(KNOB_NAMES)
        + "; docs/reference/design.md#tuning-rdip-tune)",
    )
    p.add_argument(
        "--benchmark",
        action="store_true",
        help="score each candidate by the mean of its whole-tour rate and the robustness "
        "benchmark's overall score on the tuning seed (rdip robustness; ~1 min more each)",
    )
    p.add_argument(
        "--benchmark-trials",
        type=seeds_int,
        default=3,
        help="seeds per level on the benchmark's random axes (default 3, as rdip robustness)",
    )
    p.add_argument(
        "--min-gain",
        type=real(0.0, 1.0),
        default=0.01,
        help="keep a change when it raises the score by more than this (default 0.01)",
    )
    add_solver_options(p, hidden=True)

    from rdip.experiment.studies.ablation import MECHANISM_NAMES

    p = command(sub, "ablation", cmd_ablation)
    add_design(p)
    _add_study_options(p, trials=200)
    p.add_argument(
        "--seeds", type=seed_int, nargs="+", default=[0, 1, 2], metavar="S",
        help="the evaluation seed, then the seeds the noise is measured over (default 0 1 2)",
    )  # fmt: skip
    p.add_argument(
        "--mechanisms", type=lambda t: [n.strip() for n in t.split(",")], metavar="M,M",
        help="only these (default all: " + ", ".join(MECHANISM_NAMES) + ")",
    )  # fmt: skip

    p = command(sub, "compare", cmd_compare)
    p.add_argument(
        "--designs", nargs="+", metavar="NAME|FILE",
        help="the designs (default: every shipped one, " + ", ".join(design_names()) + ")",
    )  # fmt: skip
    _add_study_options(p, trials=1000)
    p.add_argument("--seed", type=seed_int, default=0, help="the evaluation seed (default 0)")

    p = command(sub, "design", cmd_design)
    add_design(p)
    p.add_argument("--out", metavar="FILE", help="write the design as a file instead of showing it")
    p.add_argument(
        "--fields", action="store_true", help="print every field of the design schema as a table"
    )
    add_force(p, "file")
