"""What several `rdip` commands share: the parameter and catalogue options, the solver
options (defaults taken from the library), and number formatting for the terminal."""

from __future__ import annotations

import argparse
import inspect
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# ---- option types: every numeric option is checked when the command line is parsed ----------
# argparse turns an ArgumentTypeError into `rdip: error: argument --x: <message>`, exit code 2
# (rdip.cli.main), before any work starts.


def real(
    lo: float | None = None,
    hi: float | None = None,
    unit: str = "",
    *,
    lo_open: bool = False,
    hi_open: bool = False,
):
    """argparse `type=`: a finite float in [lo, hi] (an end None: unbounded; `lo_open` /
    `hi_open`: that end excluded); the error says what was expected and what was given."""
    if lo is not None and hi is not None:
        want = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        want = f"a finite number {'>' if lo_open else '>='} {lo:g}"
    elif hi is not None:
        want = f"a finite number {'<' if hi_open else '<='} {hi:g}"
    else:
        want = "a finite number"
    want += f" {unit}" if unit else ""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        ok = math.isfinite(v)
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if ok and hi is not None:
            ok = v < hi if hi_open else v <= hi
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return v

    parse.__name__ = want  # argparse's fallback name for the type
    return parse


def integer(lo: int | None = None, hi: int | None = None, what: str = "an integer"):
    """argparse `type=`: an integer in [lo, hi] (an end None: unbounded)."""
    if lo is not None and hi is not None:
        want = f"{what} in [{lo}, {hi}]"
    elif lo is not None:
        want = f"{what} >= {lo}"
    else:
        want = what if hi is None else f"{what} <= {hi}"

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return v

    parse.__name__ = want
    return parse


positive_int = integer(1)
nonnegative_int = integer(0)
# What a study may be asked for, refused at parse time beyond (docs/reference/reliability.md):
# a million tours per level is weeks of one machine (and its job list alone ~100 MB), and more
# processes than 4 per core only contend for the cores (each holds ~150 MB of CasADi).
MAX_TRIALS = 1_000_000
MAX_WORKERS = 4 * (os.cpu_count() or 1)
trials_int = integer(1, MAX_TRIALS, "a number of tours")
seeds_int = integer(1, 1000, "a number of seeds per level")  # the benchmark's random axes
workers_int = integer(0, MAX_WORKERS, f"a number of processes (at most 4 per core: {MAX_WORKERS})")
seed_int = integer(0, what="a seed (an integer)")  # NumPy's generators take seeds >= 0
percentage = real(0.0, 100.0, "%", hi_open=True)
# The solver's options: a CSV sampled at 100 Hz .. 100 kHz (the 10 ms window check needs a sample
# per window; 100 x the control rate is already 6 million rows for a 60 s transition); a dynamics
# tolerance from 1e-9 rad (below it rounding dominates) to 1 rad (an error of a radian is no
# trajectory).
sample_rate_hz = real(100.0, 1e5, "Hz")
tolerance_rad = real(1e-9, 1.0, "rad")


def int_list(lo: int, hi: int):
    """argparse `type=`: comma-separated integers, each in [lo, hi] ('25,50,100')."""
    want = f"comma-separated integers in [{lo}, {hi}]"

    def parse(text: str) -> list[int]:
        try:
            vals = [int(v) for v in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if min(vals) < lo or max(vals) > hi:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return vals

    parse.__name__ = want
    return parse


def say(msg: str) -> None:
    """Progress for the user: on stderr, so stdout stays the command's result."""
    print(msg, file=sys.stderr, flush=True)


def command(sub, name: str, func) -> argparse.ArgumentParser:
    """Add subcommand `name` that runs `func(args) -> exit code`. Its one-line help is the
    first line of func's docstring and its description the paragraph after it, so a command's
    texts live with the command."""
    doc = inspect.getdoc(func) or ""
    help_, _, description = doc.partition("\n\n")
    p = sub.add_parser(name, help=help_, description=description or help_)
    p.set_defaults(func=func)
    return p


FORCE_HELP = {
    "folder": "replace an existing --out folder that rdip did not write or that was changed "
    "since (all its content is deleted); never a link, a file, the current folder or one above "
    "it, the home folder, the cache or a folder holding an input",
    "file": "overwrite an existing output file; never a link, a device or FIFO, an input of "
    "this command or a file of an rdip output folder",
}
FORCE_HELP["either"] = f"file output: {FORCE_HELP['file']}. Folder: {FORCE_HELP['folder']}"


def add_force(p: argparse.ArgumentParser, output: str = "folder") -> None:
    """--force for a command whose --out is a `folder`, a `file` or `either` (by format);
    what it may and may not override: rdip.core.outputs."""
    p.add_argument("--force", action="store_true", help=FORCE_HELP[output])


def protected_caches(args=None) -> tuple[Path, ...]:
    """The solve caches no output may replace, lie in or hold: the default cache (also with
    --no-cache: it is still the user's) and --cache when given."""
    from rdip.feedforward.cache import default_cache_dir

    given = getattr(args, "cache", None)
    return (default_cache_dir(),) + ((Path(given),) if given else ())


def check_out_file(path, args, inputs=()) -> Path:
    """Refuse, with one line and before any computing, a single-file output `path` this command
    must not write (rdip.core.outputs.check_output_file with args.force; `inputs`: the files
    it reads, None entries ignored; the caches are protected). Returns `path` as a Path."""
    from rdip.core.guards import check_output_file

    path = Path(path)
    check_output_file(path, getattr(args, "force", False), inputs, protected_caches(args))
    return path


def load_params(path: str | None):
    from rdip.core.params import Params

    return Params() if path is None else Params.from_toml(path)


def add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="rig parameter TOML file (default: the paper's rig)"
    )


def add_scheduler(p: argparse.ArgumentParser, what: str = "tours") -> None:
    """--scheduler: where the `what` of a study run (rdip.experiment.studies.executors)."""
    from rdip.experiment.studies.executors import scheduler_arg

    p.add_argument(
        "--scheduler",
        type=scheduler_arg,
        default=scheduler_arg("local"),
        metavar="{local,serial,local-dask,ADDRESS}",
        help=f"where the {what} run: local process pool of --workers (default), serial in this "
        "process, local-dask (a Dask cluster of --workers processes for this run), or a running "
        "Dask scheduler: tcp://HOST:PORT or its scheduler file (needs rdip[dask]; "
        "docs/reference/scaling.md). The same seeds give the same results on each",
    )


def add_design(p: argparse.ArgumentParser) -> None:
    from rdip.design.names import DEFAULT_DESIGN, design_names

    p.add_argument(
        "--design",
        metavar="NAME|FILE",
        help=f"design: a named design ({', '.join(design_names())}) or a design TOML file: "
        f"weights, margins, estimator, candidate rule, controller limits (default: "
        f"{DEFAULT_DESIGN}; docs/reference/design.md)",
    )
    p.add_argument(
        "--set",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        dest="design_sets",
        help="change one field of the design, e.g. controller.latency_max=0 (repeatable; "
        "checked as the file is; `rdip design --fields` lists them)",
    )


def load_design_arg(args):
    """The design --design names (the default design without it), with every --set applied."""
    from rdip.design import load_design, with_sets

    return with_sets(load_design(getattr(args, "design", None)), getattr(args, "design_sets", []))


def add_run_out(p: argparse.ArgumentParser) -> None:
    """--out of a command that writes a run folder (`rdip run`, `rdip hil`), and --force."""
    p.add_argument(
        "--out",
        metavar="DIR",
        required=True,
        help="run folder: new, empty or an unchanged earlier run folder (else --force); "
        "written completely or not at all",
    )
    add_force(p)


def add_catalogue(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--catalogue",
        metavar="FILE",
        help="transition catalogue TOML file (default: the paper's 12 transitions)",
    )


def add_solver_options(p: argparse.ArgumentParser, hidden: bool = False) -> None:
    """The options that decide how trajectories are solved (and so their cache key).
    `hidden`: accepted but not listed (commands that only fly the solutions)."""
    from rdip.feedforward.pipeline import SEARCH_MODES, SolverSettings
    from rdip.feedforward.transcription import TRANSCRIPTIONS

    d = SolverSettings()

    def h(text: str) -> str:
        return argparse.SUPPRESS if hidden else text

    p.add_argument(
        "--sample-rate",
        type=sample_rate_hz,
        default=d.sample_rate,
        metavar="HZ",
        help=h(
            f"uniform sample rate of the CSV files (default {d.sample_rate:g} Hz, the control rate)"
        ),
    )
    p.add_argument(
        "--tol",
        type=tolerance_rad,
        default=d.tol.dynamics_tol,
        metavar="RAD",
        help=h(f"largest angle error over one knot interval (default {d.tol.dynamics_tol:g} rad)"),
    )
    p.add_argument(
        "--transcription",
        action="append",
        choices=tuple(TRANSCRIPTIONS),
        help=h(
            "restrict to these transcriptions (the last one is refined); default: explore with "
            f"{' and '.join(d.explore)}, refine with {d.final}"
        ),
    )
    p.add_argument(
        "--starts",
        type=integer(0, 1000, "a number of starts"),
        default=d.starts,
        help=f"seeded extra starts per transition (default {d.starts})",
    )
    p.add_argument(
        "--workers", type=workers_int, default=0, help="parallel processes (default: cores)"
    )
    p.add_argument(
        "--cache",
        metavar="DIR",
        help="trajectory cache (default ~/.cache/rdip/trajectories, or $RDIP_CACHE)",
    )
    p.add_argument(
        "--no-cache", action="store_true", help="always solve (the motion library stays in use)"
    )
    p.add_argument(
        "--search",
        choices=SEARCH_MODES,
        default=d.search,
        help="where each solve starts: auto (default) continues the nearest verified motions "
        "of the library and searches only where none verifies; library only continues; full "
        "only searches",
    )


def add_plant(p: argparse.ArgumentParser) -> None:
    from rdip.rig.kinds import PLANT_KINDS

    p.add_argument(
        "--plant",
        choices=PLANT_KINDS,
        default=PLANT_KINDS[0],
        help="who integrates the rig: the package's model (default) or MuJoCo",
    )


def settings_from_args(args, seed: int = 0):
    """The SolverSettings the options describe; `seed` seeds the extra starts."""
    from rdip.feedforward.pipeline import SolverSettings
    from rdip.feedforward.verify import Tolerances

    d = SolverSettings()
    explore = tuple(args.transcription) if args.transcription else d.explore
    final = args.transcription[-1] if args.transcription else d.final
    return SolverSettings(
        explore=explore,
        final=final,
        starts=args.starts,
        seed=seed,
        sample_rate=args.sample_rate,
        tol=Tolerances(dynamics_tol=args.tol),
        search=getattr(args, "search", d.search),
    )


@dataclass(frozen=True)
class SolveInputs:
    """What every command that solves (or looks up) trajectories starts from."""

    params: object  # rdip.core.params.Params
    catalogue: object  # rdip.feedforward.catalogue.Catalogue
    settings: object  # rdip.feedforward.pipeline.SolverSettings
    cache: Path | None
    workers: int


def solve_inputs(args, seed: int = 0, default_workers=None) -> SolveInputs:
    """Parameters, catalogue, solver settings, cache folder and worker count from the options;
    `default_workers()` (default: the solver's) when --workers is not given."""
    from rdip.feedforward.batch import default_workers as solver_workers
    from rdip.feedforward.catalogue import load_catalogue

    return SolveInputs(
        load_params(args.params),
        load_catalogue(args.catalogue),
        settings_from_args(args, seed),
        cache_from_args(args),
        args.workers or (default_workers or solver_workers)(),
    )


def cache_from_args(args) -> Path | None:
    from rdip.feedforward.cache import default_cache_dir

    return None if args.no_cache else Path(args.cache or default_cache_dir())


def pi_str(v: float) -> str:
    """An angle as a multiple of pi where it is one ('0', 'pi', '-2 pi'), else 4 digits."""
    k = v / np.pi
    if abs(k) < 1e-12:
        return "0"
    if abs(k - round(k)) < 1e-12:
        return {1: "pi", -1: "-pi"}.get(round(k), f"{round(k)} pi")
    return f"{v:.4g}"


def eig_str(eig: np.ndarray) -> str:
    """Eigenvalues, complex pairs once as re±im j."""
    parts = []
    for lam in eig:
        if abs(lam.imag) < 1e-12:
            parts.append(f"{lam.real:+.4g}")
        elif lam.imag > 0:
            parts.append(f"{lam.real:+.3g}±{lam.imag:.4g}j")
    return "  ".join(parts)
