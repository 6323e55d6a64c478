"""`rdip params`, `rdip equilibria`, `rdip transitions`, `rdip hold`: what the model, the
catalogue and the hold gains say, printed for the terminal."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rdip.cli.common import (
    add_catalogue,
    add_design,
    add_force,
    add_params,
    command,
    eig_str,
    load_design_arg,
    load_params,
    pi_str,
    protected_caches,
)
from rdip.core.hardware import SAMPLE_PERIOD


def cmd_params(args) -> int:
    """show the active rig parameters or write a template TOML

    Print the active parameters with units and the lumped h-terms, or write them as an editable
    TOML template (--write-template).
    """
    from rdip.core.guards import check_output_file
    from rdip.core.model import h_terms
    from rdip.core.params import Params
    from rdip.core.textable import format_table

    out = Path(args.write_template) if args.write_template else None
    if out is not None:  # before reading anything
        check_output_file(out, args.force, (args.params,), protected_caches(args))
    params = load_params(args.params)
    if out is not None:
        params.to_toml(out)
        print(
            f"wrote {out}: parameter template ({len(Params.names())} fields, hash "
            f"{params.content_hash()}); edit it and pass it with --params"
        )
        return 0
    rows = [
        (n, f"{getattr(params, n):.6g}", params.accepted_text(n), u, d)
        for n, u, d in Params.fields()
    ]
    source = args.params or "built-in (the paper's rig, docs/reference/model.md#parameters)"
    print(f"parameters: {source}   content hash {params.content_hash()}")
    print(format_table(("field", "value", "accepted", "unit", "meaning"), rows, left=(0, 3, 4)))
    print(
        "accepted: where each field may lie given the others (plausible tabletop-to-lab rigs; "
        "docs/reference/model.md#parameters)"
    )
    h = h_terms(params.vector())
    print(
        "\nlumped terms (docs/reference/model.md): "
        + "  ".join(
            f"{k}={float(h[k]):.5g}" for k in ("h1", "h2", "h3", "h4", "h5", "h6", "h7", "h8", "h9")
        )
    )
    return 0


def cmd_equilibria(args) -> int:
    """the equilibria, their eigenvalues and controllability

    Linearise the model at every equilibrium and print eigenvalues, stability and the rank of
    the controllability matrix (integral state included).
    """
    from rdip.core.equilibria import analyse_equilibrium, equilibria
    from rdip.core.model import dynamics

    params = load_params(args.params)
    print(f"equilibria of the 7-state model (parameter hash {params.content_hash()})")
    for ep in equilibria():
        an = analyse_equilibrium(ep, params)
        resid = float(np.max(np.abs(dynamics(ep.state, 0.0, params))))
        angles = ", ".join(pi_str(v) for v in ep.angles)
        verdict = (
            "UNSTABLE"
            if an.unstable
            else "stable (pendulum modes damped; arm chain is a triple integrator)"
        )
        print(
            f"\n{ep.name}  {ep.label:<9}  (theta, alpha, beta) = ({angles})   |f(x,0)| = {resid:.1e}"
        )
        print(f"  eigenvalues [1/s]: {eig_str(an.eigenvalues)}")
        print(f"  {verdict}; max Re = {an.eigenvalues.real.max():+.4g}")
        ok = "full" if an.controllable else "DEFICIENT"
        print(
            f"  controllability: rank {an.controllability_rank}/7 (Krylov), "
            f"min PBH rank {an.pbh_rank_min}/7 -> {ok}"
        )
    return 0


def cmd_hold(args) -> int:
    """the LQ hold gains at each equilibrium

    Print the hold LQR of a design (--design; default: the default design) at every
    equilibrium: closed-loop poles, damping, return difference, phase and delay margins,
    discrete gains.
    """
    from rdip.design.apply import holds_for
    from rdip.feedback.hold import loop_margins

    params = load_params(args.params)
    design = load_design_arg(args)
    Q, R = design.hold.Q, design.hold.R
    print(
        f"LQ hold of design '{design.name}', Q = diag{tuple(float(q) for q in np.diag(Q))}, "
        f"R = {R[0, 0]:g}, dt = {1e3 * SAMPLE_PERIOD:g} ms (parameters {params.content_hash()})"
    )
    for d in holds_for(design, params).values():
        ep = d.equilibrium
        m = loop_margins(d)
        pc = d.poles_c
        zeta = -pc.real / np.abs(pc)
        print(f"\n{ep.name} {ep.label}")
        print(f"  closed-loop poles [1/s]: {eig_str(np.sort_complex(pc))}")
        print(
            f"  min damping ratio {zeta.min():.3f}; slowest |Re| {-pc.real.max():.3f} 1/s; "
            f"max |z| (discrete) {np.abs(d.poles_d).max():.5f}"
        )
        print(
            f"  min |1 + L(jw)| = {m['min_return_difference']:.4f}; phase margin "
            f"{m['phase_margin_deg']:.1f} deg at {m['crossover_rad_s']:.1f} rad/s; delay "
            f"margin {1e3 * m['delay_margin_s']:.1f} ms"
        )
        print("  K_d = [" + ", ".join(f"{k:.3f}" for k in d.K_d[0]) + "]  (u = -K (x - x_ep))")
    return 0


def cmd_transitions(args) -> int:
    """the table of the transition catalogue

    Print the transitions (boundary states, durations, limits) and check that their order is an
    Eulerian circuit.
    """
    from rdip.core.textable import format_table
    from rdip.feedforward.catalogue import load_catalogue

    params = load_params(args.params)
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
                "(" + ", ".join(pi_str(v) for v in t.x0[:3]) + ")",
                "(" + ", ".join(pi_str(v) for v in t.xT[:3]) + ")",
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


def register(sub) -> None:
    p = command(sub, "params", cmd_params)
    add_params(p)
    p.add_argument("--write-template", metavar="FILE", help="write the parameters as TOML to FILE")
    add_force(p, "file")

    p = command(sub, "equilibria", cmd_equilibria)
    add_params(p)

    p = command(sub, "transitions", cmd_transitions)
    add_params(p)
    add_catalogue(p)

    p = command(sub, "hold", cmd_hold)
    add_params(p)
    add_design(p)
