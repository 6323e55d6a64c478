"""The `rdip` command line: parse, call the library, write files, return an exit code.

Errors the user can act on are printed as one line `rdip: error: ...` with exit code 2; nothing
is printed as a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rdip.errors import RdipError


def _load_params(path: str | None):
    from rdip.params import Params

    return Params() if path is None else Params.from_toml(path)


def _add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--params", metavar="FILE", help="rig parameter TOML file (default: the paper's rig)"
    )


def _add_catalogue(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--catalogue",
        metavar="FILE",
        help="transition catalogue TOML file (default: the paper's 12 transitions)",
    )


# ---- rdip params --------------------------------------------------------------------------------


def cmd_params(args) -> int:
    from rdip.model import h_terms
    from rdip.params import Params
    from rdip.textable import format_table

    params = _load_params(args.params)
    if args.write_template:
        out = Path(args.write_template)
        if out.exists() and not args.force:
            raise RdipError(f"{out}: exists (use --force to overwrite)")
        params.to_toml(out)
        print(
            f"wrote {out}: parameter template ({len(Params.names())} fields, hash "
            f"{params.content_hash()}); edit it and pass it with --params"
        )
        return 0
    rows = [(n, f"{getattr(params, n):.6g}", u, d) for n, u, d in Params.fields()]
    source = args.params or "built-in (SPEC.md Table 1)"
    print(f"parameters: {source}   content hash {params.content_hash()}")
    print(format_table(("field", "value", "unit", "meaning"), rows, left=(0, 2, 3)))
    h = h_terms(params.vector())
    print(
        "\nlumped terms (SPEC.md section 2): "
        + "  ".join(
            f"{k}={float(h[k]):.5g}" for k in ("h1", "h2", "h3", "h4", "h5", "h6", "h7", "h8", "h9")
        )
    )
    return 0


# ---- rdip equilibria ----------------------------------------------------------------------------


def cmd_equilibria(args) -> int:
    from rdip.equilibria import analyse_equilibrium, equilibria
    from rdip.model import dynamics

    params = _load_params(args.params)
    print(f"equilibria of the 7-state model (parameter hash {params.content_hash()})")
    for ep in equilibria(2):
        an = analyse_equilibrium(ep, params)
        resid = float(np.max(np.abs(dynamics(ep.state, 0.0, params))))
        angles = ", ".join(_pi_str(v) for v in ep.angles)
        verdict = (
            "UNSTABLE"
            if an.unstable
            else "stable (pendulum modes damped; arm chain is a triple integrator)"
        )
        print(
            f"\n{ep.name}  {ep.label:<9}  (theta, alpha, beta) = ({angles})   |f(x,0)| = {resid:.1e}"
        )
        print(f"  eigenvalues [1/s]: {_eig_str(an.eigenvalues)}")
        print(f"  {verdict}; max Re = {an.eigenvalues.real.max():+.4g}")
        ok = "full" if an.controllable else "DEFICIENT"
        print(
            f"  controllability: rank {an.controllability_rank}/7 (Krylov), "
            f"min PBH rank {an.pbh_rank_min}/7 -> {ok}"
        )
    return 0


def _pi_str(v: float) -> str:
    k = v / np.pi
    if abs(k) < 1e-12:
        return "0"
    if abs(k - round(k)) < 1e-12:
        return {1: "pi", -1: "-pi"}.get(round(k), f"{round(k)} pi")
    return f"{v:.4g}"


def _eig_str(eig: np.ndarray) -> str:
    parts = []
    for lam in eig:
        if abs(lam.imag) < 1e-12:
            parts.append(f"{lam.real:+.4g}")
        elif lam.imag > 0:
            parts.append(f"{lam.real:+.3g}±{lam.imag:.4g}j")
    return "  ".join(parts)


# ---- rdip transitions ---------------------------------------------------------------------------


def cmd_transitions(args) -> int:
    from rdip.catalogue import load_catalogue
    from rdip.textable import format_table

    params = _load_params(args.params)
    cat = load_catalogue(args.catalogue)
    rows = []
    for t in cat:
        lim = t.limits
        extra = []
        if lim.alpha_bounds:
            extra.append(f"alpha in {list(lim.alpha_bounds)}")
        if lim.beta_bounds:
            extra.append(f"beta in {list(lim.beta_bounds)}")
        if lim.alpha_dot_max:
            extra.append(f"|alpha_dot|<={lim.alpha_dot_max:g}")
        if lim.beta_dot_max:
            extra.append(f"|beta_dot|<={lim.beta_dot_max:g}")
        rows.append(
            (
                t.number,
                f"{t.start.name} -> {t.end.name}",
                "(" + ", ".join(_pi_str(v) for v in t.x0[:3]) + ")",
                "(" + ", ".join(_pi_str(v) for v in t.xT[:3]) + ")",
                f"{t.T:.3f}",
                f"{lim.theta_max:g}",
                f"{lim.theta_dot_max:g}",
                f"{lim.u_max:g}",
                "; ".join(extra) or "-",
            )
        )
    print(f"catalogue: {cat.name} ({cat.source}); parameter hash {params.content_hash()}")
    print(
        format_table(
            (
                "#",
                "from -> to",
                "x*(0) (th, a, b)",
                "x*(T)",
                "T [s]",
                "theta_lim",
                "thetadot_lim",
                "u_lim",
                "extra bounds",
            ),
            rows,
            left=(0, 1, 8),
        )
    )
    problems = cat.chain_problems()
    if cat.is_eulerian_circuit():
        print(
            f"\nflight order: an Eulerian circuit ({len(cat)} directed edges, each once, "
            f"closed at {cat.transitions[0].start.name})"
        )
    elif problems:
        print("\nflight order does not chain: " + "; ".join(problems))
    else:
        print("\nflight order chains into a closed tour, but not every directed edge appears once")
    return 0


# ---- entry point --------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rdip",
        description="Transition control of a rotary double inverted pendulum (SPEC.md).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "params",
        help="show the active rig parameters or write a template TOML",
        description="Print the active parameters with units and the lumped h-terms, "
        "or write them as an editable TOML template (--write-template).",
    )
    _add_params(p)
    p.add_argument("--write-template", metavar="FILE", help="write the parameters as TOML to FILE")
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser(
        "equilibria",
        help="the four equilibria, their eigenvalues and controllability",
        description="Linearise the model at EP0..EP3 and print eigenvalues, stability "
        "and the rank of the controllability matrix (integral state included).",
    )
    _add_params(p)
    p.set_defaults(func=cmd_equilibria)

    p = sub.add_parser(
        "transitions",
        help="the table of the transition catalogue",
        description="Print the transitions (boundary states, durations, limits) and "
        "check that their order is an Eulerian circuit.",
    )
    _add_params(p)
    _add_catalogue(p)
    p.set_defaults(func=cmd_transitions)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RdipError as e:
        print(f"rdip: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        sys.stderr.close()  # the reader (e.g. `head`) went away; that is not an error
        return 0
    except KeyboardInterrupt:
        print("rdip: interrupted; no partial output was kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
