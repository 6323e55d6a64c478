"""`rdip solve` and `rdip mesh-study`: optimal feedforward trajectories by direct collocation."""

from __future__ import annotations

from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_force,
    add_params,
    add_solver_options,
    command,
    int_list,
    load_params,
    positive_int,
    protected_caches,
    say,
    seed_int,
    solve_inputs,
)
from rdip.core.errors import RdipError


def _select(cat, args):
    if args.all == (args.transition is not None):
        raise RdipError("give exactly one of --all or --transition K")
    return list(cat) if args.all else [cat.get(args.transition)]


def cmd_solve(args) -> int:
    """optimal feedforward trajectories by direct collocation

    Solve the minimum-energy transitions (docs/reference/feedforward.md), verify every solution
    independently, refine the mesh until the dynamics error is below --tol, and write
    transition_KK.csv + .json sidecars, solve_summary.txt and figures 8 and 9 to --out.
    Solutions are cached by provenance.
    """
    from rdip.core.guards import check_output_folder
    from rdip.feedforward import batch
    from rdip.feedforward.batch import solve_transitions, write_solve_folder
    from rdip.feedforward.table import solve_table
    from rdip.viz.feedforward import write_solve_figures

    inp = solve_inputs(args, seed=args.seed)
    params, cat = inp.params, inp.catalogue
    transitions = _select(cat, args)
    if args.out:  # before solving: a bad --out fails now, not after minutes
        inputs = (args.params, args.catalogue)
        check_output_folder(
            Path(args.out), batch.SOLVE_KIND, args.force, protected_caches(args), inputs
        )
    say(
        f"solving {len(transitions)} transition(s) for parameters {params.content_hash()} "
        f"({inp.workers} worker(s), cache {inp.cache or 'off'})"
    )
    items = solve_transitions(
        transitions,
        params,
        inp.settings,
        inp.cache,
        inp.workers,
        args.verbose,
        min_time=args.min_time,
    )
    table = solve_table(items)
    print(table)
    if args.out:
        out = Path(args.out)
        stored = [i.stored for i in items]
        shown = []

        def figures(stage):
            shown.append(write_solve_figures(stage, stored, cat.showcase().number))

        write_solve_folder(out, items, table, figures, args.force, inp.cache)
        print(
            f"wrote {len(items)} trajectory files (+ sidecars), {batch.SOLVE_SUMMARY}, "
            f"{batch.FIGURE_STATES} (transition {shown[0]}) and {batch.FIGURE_INPUTS} to {out}"
        )
    return 0


def cmd_mesh_study(args) -> int:
    """cost and error of one transition versus N

    Solve one transition from the straight-line guess on several meshes and print a Markdown
    table of cost, dynamics error, collocation error and 10 ms window error
    (docs/reference/feedforward.md).
    """
    from rdip.feedforward.catalogue import load_catalogue
    from rdip.feedforward.mesh_study import MARKDOWN_HEADER, mesh_study
    from rdip.feedforward.problem import TransitionProblem
    from rdip.feedforward.transcription import TRANSCRIPTIONS

    params = load_params(args.params)
    cat = load_catalogue(args.catalogue)
    tr = cat.get(args.transition) if args.transition is not None else cat.showcase()
    rows = mesh_study(
        TransitionProblem(tr, params),
        args.N,
        args.transcription or tuple(TRANSCRIPTIONS),
        progress=lambda row: say(row.markdown()),
    )
    print(
        f"Transition {tr.label}, T = {tr.T:g} s, straight-line guess, IPOPT; parameters "
        f"{params.content_hash()}.\n"
    )
    print(MARKDOWN_HEADER)
    print("\n".join(row.markdown() for row in rows))
    return 0


def register(sub) -> None:
    from rdip.feedforward.problem import MIN_TIME_ENERGY_WEIGHT
    from rdip.feedforward.transcription import TRANSCRIPTIONS

    p = command(sub, "solve", cmd_solve)
    add_params(p)
    add_catalogue(p)
    p.add_argument("--all", action="store_true", help="every transition of the catalogue")
    p.add_argument("--transition", type=positive_int, metavar="K", help="only transition K")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="output folder: new, empty or an unchanged earlier `rdip solve --out` (else "
        "--force); written completely or not at all",
    )
    add_force(p)
    add_solver_options(p)
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the extra starts")
    p.add_argument(
        "--min-time",
        action="store_true",
        help=f"free T: minimise T + {MIN_TIME_ENERGY_WEIGHT:g} * integral u^2 under the same "
        "limits; the table compares the shortest T with the catalogue's",
    )
    p.add_argument("--verbose", action="store_true", help="log every solver step")

    p = command(sub, "mesh-study", cmd_mesh_study)
    add_params(p)
    add_catalogue(p)
    p.add_argument(
        "--transition",
        type=positive_int,
        metavar="K",
        help="the transition (default: the catalogue's swing-up from all-down to all-up)",
    )
    p.add_argument(
        "--N",
        type=int_list(2, 2000),  # 2000 segments already take the solver many minutes
        default="25,50,100,200,400",
        help="comma-separated segment counts",
    )
    p.add_argument("--transcription", action="append", choices=tuple(TRANSCRIPTIONS))
