"""`rdip tune` (choose a design's weights by Monte Carlo tours on tuning seeds) and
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
    say,
    seed_int,
    solve_inputs,
)

TUNING_SEED = 1000  # disjoint from the evaluation seed 0 of `rdip montecarlo` and the docs


def cmd_tune(args) -> int:
    """tune a design's weights by seeded Monte Carlo tours (tuning seeds, not evaluation ones)

    From --design (default: the default design), scale each knob (tracking and hold weights,
    terminal weight, estimator noise) up and down in turn and keep a change when the mean
    whole-tour success rate over --perturb levels rises; --trials tours per level on --seed
    (default 1000, disjoint from the evaluation seed 0). Writes the tuned design to --out
    with its provenance (base, seeds, levels, score, every evaluation).
    """
    from rdip.cli.tour import tour_schedule
    from rdip.design.tune import tune
    from rdip.experiment.montecarlo import default_workers, run_montecarlo, summarise
    from rdip.rig.plant import get_profile

    if args.seed == 0:
        say("warning: --seed 0 is the evaluation seed; figures tuned on it are not honest")
    out = check_out_file(args.out, args, (args.params, args.catalogue, args.design))
    base = load_design_arg(args)
    inp = solve_inputs(args, default_workers=default_workers)
    profile = get_profile("rig")
    levels = sorted(set(args.perturb))
    x0 = inp.catalogue.transitions[0].x0

    def evaluate(design):
        schedule = tour_schedule(inp, design, profile, progress=lambda _m: None)
        results = run_montecarlo(
            schedule,
            inp.params,
            profile,
            x0,
            levels,
            args.trials,
            args.seed,
            inp.workers,
            progress=lambda _m: None,
        )
        study = summarise(results, levels, [t.number for t in inp.catalogue], args.seed)
        return tuple(study.tour_rates)

    say(
        f"rdip tune: from design '{base.name}', {args.trials} tours x +-{levels} %, tuning "
        f"seed {args.seed}, {inp.workers} workers"
    )
    best, history = tune(base, evaluate, rounds=args.rounds, progress=say)
    name = args.name or f"{base.name}-tuned"
    tuned = best.renamed(name, f"tuned by rdip tune from '{base.name}'")
    provenance = {
        "tuned_from": base.name,
        "tuned_from_hash": base.content_hash(),
        "tuning_seed": args.seed,
        "tuning_levels_percent": levels,
        "tuning_trials_per_level": args.trials,
        "score": max(e.score for e in history),
        "base_score": history[0].score,
        "evaluations": [e.as_dict() for e in history],
    }
    tuned.to_toml(out, provenance)
    print(
        f"tuned design '{name}' ({tuned.content_hash()}): mean whole-tour success "
        f"{history[0].score:.3f} -> {provenance['score']:.3f} on the tuning seeds "
        f"({len(history)} evaluations); wrote {out}"
    )
    return 0


def cmd_design(args) -> int:
    """show a design (a name or a file), or write it as a design file to edit (--out)"""
    design = load_design_arg(args)
    if args.out:
        out = check_out_file(args.out, args, (args.design,))
        design.to_toml(out)
        print(f"wrote design '{design.name}' ({design.content_hash()}) to {out}")
        return 0
    print(design.to_toml_text(), end="")
    return 0


def register(sub) -> None:
    p = command(sub, "tune", cmd_tune)
    add_params(p)
    add_catalogue(p)
    add_design(p)
    p.add_argument("--out", metavar="FILE", required=True, help="the tuned design file to write")
    add_force(p, "file")
    p.add_argument("--name", help="name of the tuned design (default: BASE-tuned)")
    p.add_argument("--trials", type=positive_int, default=200, help="tours per level (default 200)")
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
    add_solver_options(p, hidden=True)

    p = command(sub, "design", cmd_design)
    add_design(p)
    p.add_argument("--out", metavar="FILE", help="write the design as a file instead of showing it")
    add_force(p, "file")
