"""`rdip library build` and `rdip library list`: the library of verified motions."""

from __future__ import annotations

from pathlib import Path

from rdip.cli.common import (
    add_catalogue,
    add_force,
    add_params,
    add_solver_options,
    command,
    integer,
    protected_caches,
    real,
    say,
    solve_inputs,
)
from rdip.core.errors import RdipError


def cmd_library_build(args) -> int:
    """solve every shipped design's motions and write them as a motion library

    For each shipped design: its transitions as it solves them (inside its margins, kept by its
    candidate rule) and the energy-optimal ones at the catalogue's limits, each by the full
    multi-start search (the solve cache is used; `--no-cache` solves again), written to --out
    as a library (library.json + one gzip file per motion, with checksums and this command's
    provenance). `--out src/rdip/data/library` rebuilds the library shipped with the package.
    """
    from rdip.core.guards import check_output_folder
    from rdip.core.outputs import output_folder
    from rdip.design.names import design_names
    from rdip.feedforward.library import KIND, MANIFEST, write_library
    from rdip.feedforward.library_build import EXPLORE_SEED, build_motions

    out = Path(args.out)
    if out.exists() and (not out.is_dir() or out.is_symlink()):
        raise RdipError(f"{out}: not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MANIFEST).is_file() and not args.force:
        raise RdipError(
            f"{out}: not empty and holds no motion library ({MANIFEST}); give a new or empty "
            "folder, or --force"
        )
    # A library folder is replaced whole (the shipped one carries no output marker); every
    # other rule of an --out folder holds, checked now, before minutes of solving.
    replace = args.force or (out / MANIFEST).is_file()
    check_output_folder(out, KIND, replace, protected_caches(args))
    inp = solve_inputs(args)
    designs = args.design or list(design_names())
    motions, counts = build_motions(
        inp.params, inp.catalogue, designs, inp.settings, inp.cache, inp.workers,
        args.explore, args.explore_off, say,
    )  # fmt: skip
    with output_folder(out, KIND, replace, protected_caches(args)) as stage:
        doc = write_library(
            stage,
            motions,
            {
                "command": "rdip library build",
                "designs": designs,
                "explored_rigs": {
                    "count": args.explore,
                    "off": args.explore_off,
                    "seed": EXPLORE_SEED,
                },
                "params_hash": inp.params.content_hash(),
                "catalogue": str(inp.catalogue.source),
            },
        )
    print(
        f"wrote {len(doc['motions'])} motions to {out}: {counts['designs']} of the designs, "
        f"{counts['alternatives']} alternatives found on {counts['explored']} neighbouring rigs"
    )
    return 0


def cmd_library_list(args) -> int:
    """the motions a solve may start from: yours (the solve cache) and the shipped ones"""
    from rdip.cli.common import cache_from_args
    from rdip.core.textable import format_table
    from rdip.feedforward.library import open_library, read_manifest, shipped_dir

    lib = open_library(cache_from_args(args), say, Path(args.library) if args.library else None)
    rows = []
    for m in lib.motions:
        r = m.record
        rows.append(
            (
                "shipped" if m.shipped else "yours",
                r["number"],
                r["mode"],
                f"{r['T']:.3f}",
                f"{r['energy']:.2f}",
                r["n_segments"],
                r["params_hash"],
                "tube" if r["candidate"] else "energy",
                r["search"],
                r["key"],
            )
        )
    print(
        format_table(
            ("library", "#", "mode", "T [s]", "J", "N", "parameters", "rule", "found by", "key"),
            rows,
            left=(0, 2, 6, 7, 8, 9),
        )
    )
    try:
        prov = read_manifest(Path(args.library) if args.library else shipped_dir())["provenance"]
        say(
            f"shipped library: {prov.get('command')} (rdip {prov.get('rdip_version')}, "
            f"{prov.get('created')}; designs {', '.join(prov.get('designs', []))})"
        )
    except RdipError as e:
        say(f"shipped library: {e}")
    return 0


def cmd_library(args) -> int:
    """the library of verified motions every solve starts from: build it, list it

    `rdip library build --out DIR` solves and writes a library; `rdip library list` shows the
    motions a solve may continue (yours, from the solve cache, and the shipped ones).
    """
    return args.library_func(args)


def register(sub) -> None:
    from rdip.design.names import design_names

    p = command(sub, "library", cmd_library)
    lsub = p.add_subparsers(dest="library_command", required=True, metavar="ACTION")
    b = lsub.add_parser("build", help=cmd_library_build.__doc__.splitlines()[0])
    b.description = cmd_library_build.__doc__
    b.set_defaults(library_func=cmd_library_build)
    b.add_argument("--out", required=True, metavar="DIR", help="the library folder to write")
    b.add_argument(
        "--design",
        action="append",
        choices=design_names(),
        help="only these shipped designs (default: every one)",
    )
    b.add_argument(
        "--explore",
        type=integer(0, 50, "a number of rigs"),
        default=4,
        help="neighbouring rigs searched for alternative motions (default 4)",
    )
    b.add_argument(
        "--explore-off",
        type=real(0.0, 0.5, lo_open=True),
        default=0.10,
        help="how far each parameter of a neighbouring rig may be off (default 0.10)",
    )
    add_params(b)
    add_catalogue(b)
    add_force(b)
    add_solver_options(b)
    b.set_defaults(search="full")
    ls = lsub.add_parser("list", help=cmd_library_list.__doc__.splitlines()[0])
    ls.set_defaults(library_func=cmd_library_list)
    ls.add_argument("--library", metavar="DIR", help="a library folder instead of the shipped one")
    ls.add_argument("--cache", metavar="DIR", help="the solve cache (your library)")
    ls.add_argument("--no-cache", action="store_true", help="the shipped library only")
