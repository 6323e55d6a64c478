"""What several `rdip` commands share: the parameter and catalogue options, the solver
options (defaults taken from the library), and number formatting for the terminal."""

from __future__ import annotations

import argparse
import inspect
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip.core.errors import RdipError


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


def add_force(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out that rdip did not write (never the current, home or "
        "cache folder)",
    )


def load_params(path: str | None):
    from rdip.core.params import Params

    return Params() if path is None else Params.from_toml(path)


def add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="rig parameter TOML file (default: the paper's rig)"
    )


def add_catalogue(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--catalogue",
        metavar="FILE",
        help="transition catalogue TOML file (default: the paper's 12 transitions)",
    )


def add_solver_options(p: argparse.ArgumentParser, hidden: bool = False) -> None:
    """The options that decide how trajectories are solved (and so their cache key).
    `hidden`: accepted but not listed (commands that only fly the solutions)."""
    from rdip.feedforward.pipeline import SolverSettings
    from rdip.feedforward.transcription import TRANSCRIPTIONS

    d = SolverSettings()

    def h(text: str) -> str:
        return argparse.SUPPRESS if hidden else text

    p.add_argument(
        "--sample-rate",
        type=float,
        default=d.sample_rate,
        metavar="HZ",
        help=h(
            f"uniform sample rate of the CSV files (default {d.sample_rate:g} Hz, the control rate)"
        ),
    )
    p.add_argument(
        "--tol",
        type=float,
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
        type=int,
        default=d.starts,
        help=f"seeded extra starts per transition (default {d.starts})",
    )
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: cores)")
    p.add_argument(
        "--cache", metavar="DIR", help="trajectory cache (default ~/.cache/rdip or $RDIP_CACHE)"
    )
    p.add_argument("--no-cache", action="store_true", help="always solve")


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

    if not math.isfinite(args.sample_rate) or args.sample_rate <= 0:
        raise RdipError(f"--sample-rate must be a finite number > 0 Hz, got {args.sample_rate}")
    if not math.isfinite(args.tol) or args.tol <= 0:
        raise RdipError(f"--tol must be a finite number > 0 rad, got {args.tol}")
    if args.starts < 0:
        raise RdipError(f"--starts must be >= 0, got {args.starts}")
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
