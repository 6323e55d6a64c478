"""`rdip export`: write a run folder's controller tables for deployment (rdip.export).

Wired into the main parser by `rdip.cli.main.build_parser` through `register(sub)`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rdip.cli.common import add_force, command, protected_caches

FORMATS = ("mat", "c", "csv", "npz")


def cmd_export(args) -> int:
    """export a run folder's controller tables (MATLAB, C, CSV, NumPy)

    Write everything a real-time controller needs from a run folder of `rdip run`, sampled at
    the control rate: per transition t, x*, u* and the TVLQR gains K(t); the hold LQR gain
    of each equilibrium (as the run stored it; a run folder of an older rdip without them
    must be re-run); the schedule; the limits; the sign convention u = u* - K (x - x*) and
    the parameter hash. mat and npz write one file, c and csv a folder; the output is
    complete or absent, never inside the run folder, and replaces an existing file or folder
    only as --force allows. docs/reference/deployment.md describes the layouts.
    """
    from rdip.export import check_output, export_run

    run_dir, out = Path(args.run), Path(args.out)
    caches = protected_caches(args)
    check_output(args.format, out, args.force, run_dir, caches)  # before reading the run
    print(f"exporting {run_dir} as {args.format} ...", file=sys.stderr)
    tables = export_run(run_dir, args.format, out, args.force, caches)
    steps = sum(tr.n_steps for tr in tables.transitions)
    what = "file" if args.format in ("mat", "npz") else "folder"
    print(
        f"wrote {out} ({args.format} {what}): {len(tables.transitions)} transitions "
        f"({steps} control steps at {1 / tables.dt:g} Hz: t, x*, u*, K), hold gains at "
        f"{len(tables.holds)} equilibria, schedule, limits; parameters {tables.params_hash}; "
        "u = u* - K (x - x*)"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = command(sub, "export", cmd_export)
    p.add_argument("--run", metavar="DIR", required=True, help="run folder of `rdip run --out`")
    p.add_argument("--format", required=True, choices=FORMATS, help="output format")
    p.add_argument(
        "--out",
        metavar="PATH",
        required=True,
        help="output file (mat, npz) or folder (c, csv), outside the run folder; a folder may be "
        "new, empty or an unchanged earlier export of the same format (else --force)",
    )
    add_force(p, "either")
    return p
