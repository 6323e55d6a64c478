"""`rdip faults`: the fault-injection table of docs/reference/reliability.md, flown on the simulated rig."""

from __future__ import annotations

import json
from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_force,
    add_params,
    add_solver_options,
    command,
    integer,
    protected_caches,
    say,
    seed_int,
    solve_inputs,
)

KIND = "faults"  # the output folder's kind (rdip.core.outputs)
TABLE = "faults.md"
RECORDS = "faults.json"


def cmd_faults(args) -> int:
    """fault injection: how the supervisor reacts, and the safe stop, fault by fault

    Fly one transition of the catalogue (default: the showcase swing-up) on the paper's rig
    (profile rig, seeded) once per fault case of rdip.experiment.studies.faults: encoder jumps, frozen
    encoders, a dropped sample and command, a weaker drive, a parameter file 20 % off, another
    transition's trajectory. Print a Markdown table: when the fault was injected, how soon the
    supervisor found it and why, the peak |theta| after it against the limit + margin, how
    soon the arm was braked to rest, and the verdict. --out also writes the table and the
    records (JSON). Trajectories come from the solve cache. Exit code 1 if a case fails.
    """
    from rdip.core.guards import check_output_folder
    from rdip.experiment.studies.faults import (
        FAULT_CASES,
        fault_case,
        fly_fault_case,
        other_transition,
    )
    from rdip.feedforward.batch import solve_transitions

    cases = [fault_case(n) for n in args.case] if args.case else list(FAULT_CASES)
    out = Path(args.out) if args.out else None
    if out is not None:  # before computing: a bad --out fails now
        inputs = (args.params, args.catalogue)
        check_output_folder(out, KIND, args.force, protected_caches(args), inputs)
    inp = solve_inputs(args)
    params, cat = inp.params, inp.catalogue
    tr = cat.showcase() if args.transition is None else cat.get(args.transition)
    other = cat.get(other_transition(cat, tr.number))
    needed = [tr] if other is tr else [tr, other]

    def solve_for(p, transitions):
        items = solve_transitions(
            transitions, p, inp.settings, inp.cache, inp.workers, progress=say
        )
        return {it.stored.number: it.stored.knots for it in items}

    trajectories = solve_for(params, needed)
    say(
        f"rdip faults: {len(cases)} case(s) on transition {tr.number} ({tr.start.name} -> "
        f"{tr.end.name}), profile rig, seed {args.seed}"
    )
    results = []
    for case in cases:
        res = fly_fault_case(
            case,
            cat,
            tr.number,
            trajectories,
            params,
            seed=args.seed,
            solve=lambda p: solve_for(p, [tr]),
        )
        say(f"  {case.name}: {res.verdict}")
        results.append(res)
    table = fault_table(results, tr.number, args.seed)
    print(table)
    if out is not None:
        write_faults(out, table, results, args.force, protected_caches(args))
        print(f"wrote {TABLE} and {RECORDS} to {out}")
    return 1 if any(r.problems for r in results) else 0


def fault_table(results, number: int, seed: int) -> str:
    """The Markdown table of docs/reference/reliability.md#fault-injection."""
    head = (
        "| fault | injected | detected after [ms] | reason | peak \\|theta\\| after [rad] of "
        "limit + margin | arm at rest after [s] | brake's arm rate | verdict |"
    )
    rows = [head, "|" + "---|" * 8]
    ref = next((r for r in results if r.case.kind == "none"), None)
    for r in results:
        rows.append("| " + " | ".join(_cells(r, ref)) + " |")
    note = (
        f"Transition {number} on the rig profile (seed {seed}); times from the start of the "
        "flight; peak |theta| of the rig's true arm angle from the injection on; at rest: from "
        "the fault being found to the drive disabled."
    )
    return note + "\n\n" + "\n".join(rows)


def _cells(r, ref) -> list[str]:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    if r.refused:
        return [
            r.what,
            "before the flight",
            "0 (refused)",
            _md(r.refused),
            "-",
            "-",
            "-",
            r.verdict,
        ]
    if r.injected_s is None:
        injected = r.injected_in
    else:
        injected = f"t = {r.injected_s:.3f} s ({r.injected_in})"
    if r.detected_s is None:
        reason = (
            f"not detected; max \\|alpha - alpha*\\| {r.max_alpha_error_rad:.3f} rad, "
            f"\\|beta - beta*\\| {r.max_beta_error_rad:.3f} rad"
        )
        if ref is not None and r is not ref:
            reason += f" (no fault: {ref.max_alpha_error_rad:.3f}, {ref.max_beta_error_rad:.3f})"
        reason += "; transition " + ("succeeded" if r.success else "failed")
        detected = "-"
    else:
        reason = _md(r.reason.split(": ", 1)[-1])
        detected = (
            f(r.reaction_ms, ".0f") if r.reaction_ms is not None else (f"t = {r.detected_s:.3f} s")
        )
    peak = f"{r.peak_abs_theta_rad:.3f} of {r.theta_limit_rad:g}"
    return [
        r.what,
        injected,
        detected,
        reason,
        peak,
        f(r.rest_after_s, ".3f"),
        r.arm_rate_source or "-",
        _md(r.verdict),
    ]


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def write_faults(out: Path, table: str, results, force: bool, caches) -> None:
    from rdip.core.fileio import atomic_write_text
    from rdip.core.outputs import output_folder

    records = [
        {
            "case": r.case.name,
            "fault": r.what,
            "injected_s": r.injected_s,
            "injected_in": r.injected_in,
            "detected_s": r.detected_s,
            "reaction_ms": r.reaction_ms,
            "reason": r.reason,
            "refused": r.refused,
            "peak_abs_theta_rad": r.peak_abs_theta_rad,
            "theta_limit_rad": r.theta_limit_rad,
            "at_rest_s": r.at_rest_s,
            "at_rest_after_s": r.rest_after_s,
            "residual_rate_rad_s": r.residual_rate_rad_s,
            "arm_rate_source": r.arm_rate_source,
            "success": r.success,
            "max_alpha_error_rad": r.max_alpha_error_rad,
            "max_beta_error_rad": r.max_beta_error_rad,
            "verdict": r.verdict,
        }
        for r in results
    ]
    with output_folder(out, KIND, force, caches) as stage:
        atomic_write_text(stage / TABLE, table + "\n")
        atomic_write_text(stage / RECORDS, json.dumps({"cases": records}, indent=1) + "\n")


def register(sub) -> None:
    from rdip.experiment.studies.faults import FAULT_CASES

    p = command(sub, "faults", cmd_faults)
    add_params(p)
    add_catalogue(p)
    p.add_argument(
        "--transition",
        type=integer(1, what="a transition number"),
        metavar="K",
        help="the transition to fly (default: the catalogue's showcase, the paper's 11)",
    )
    p.add_argument(
        "--case",
        action="append",
        metavar="NAME",
        help=f"only these cases (repeatable): {', '.join(c.name for c in FAULT_CASES)}",
    )
    p.add_argument("--seed", type=seed_int, default=1, help="seed of the rig's mismatch")
    p.add_argument("--out", metavar="DIR", help="also write faults.md and faults.json here")
    add_force(p)
    add_solver_options(p, hidden=True)
