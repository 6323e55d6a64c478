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


def _add_tour_options(p: argparse.ArgumentParser) -> None:
    """Options shared by the commands that fly tours (`run`, `montecarlo`): the solver
    settings the trajectories are solved (or looked up in the cache) with, and the plant."""
    p.add_argument("--sample-rate", type=float, default=1000.0, help=argparse.SUPPRESS)
    p.add_argument("--tol", type=float, default=5e-5, help=argparse.SUPPRESS)
    p.add_argument("--transcription", action="append", help=argparse.SUPPRESS)
    p.add_argument("--starts", type=int, default=5, help="seeded extra starts per transition")
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: cores)")
    p.add_argument("--cache", metavar="DIR", help="trajectory cache (default ~/.cache/rdip)")
    p.add_argument("--no-cache", action="store_true", help="always solve")
    p.add_argument(
        "--plant",
        choices=("builtin", "mujoco"),
        default="builtin",
        help="who integrates the rig: the package's model (default) or MuJoCo",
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


# ---- rdip hold ----------------------------------------------------------------------------------


def cmd_hold(args) -> int:
    from rdip.equilibria import equilibria
    from rdip.lqr import Q_HOLD, R_HOLD, design_hold, loop_margins

    params = _load_params(args.params)
    print(
        f"LQ hold, Q = diag{tuple(float(q) for q in np.diag(Q_HOLD))}, R = {R_HOLD[0, 0]:g}, "
        f"dt = 1 ms (parameters {params.content_hash()})"
    )
    for ep in equilibria(2):
        d = design_hold(ep, params)
        m = loop_margins(d)
        pc = d.poles_c
        zeta = -pc.real / np.abs(pc)
        print(f"\n{ep.name} {ep.label}")
        print(f"  closed-loop poles [1/s]: {_eig_str(np.sort_complex(pc))}")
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


# ---- rdip solve ---------------------------------------------------------------------------------


def _settings_from_args(args):
    from rdip.feedforward import SolverSettings
    from rdip.verify import Tolerances

    if args.sample_rate <= 0:
        raise RdipError(f"--sample-rate must be > 0 Hz, got {args.sample_rate}")
    if args.tol <= 0:
        raise RdipError(f"--tol must be > 0 rad, got {args.tol}")
    explore = (
        tuple(args.transcription) if args.transcription else ("trapezoidal", "hermite-simpson")
    )
    final = args.transcription[-1] if args.transcription else "hermite-simpson"
    return SolverSettings(
        explore=explore,
        final=final,
        starts=args.starts,
        seed=getattr(args, "seed_solver", args.seed),
        sample_rate=args.sample_rate,
        tol=Tolerances(dynamics_tol=args.tol),
    )


def _select(cat, args):
    if args.all == (args.transition is not None):
        raise RdipError("give exactly one of --all or --transition K")
    return list(cat) if args.all else [cat.get(args.transition)]


def cmd_solve(args) -> int:
    from rdip.batch import default_workers, solve_transitions, write_items
    from rdip.catalogue import load_catalogue
    from rdip.fileio import atomic_write_text, staged_directory
    from rdip.plots.feedforward import figure_inputs, figure_states, save_figure
    from rdip.trajfile import default_cache_dir

    params = _load_params(args.params)
    cat = load_catalogue(args.catalogue)
    transitions = _select(cat, args)
    settings = _settings_from_args(args)
    cache = None if args.no_cache else Path(args.cache or default_cache_dir())
    workers = args.workers or default_workers()
    print(
        f"solving {len(transitions)} transition(s) for parameters {params.content_hash()} "
        f"({workers} worker(s), cache {cache or 'off'})",
        file=sys.stderr,
    )
    items = solve_transitions(
        transitions, params, settings, cache, workers, args.verbose, min_time=args.min_time
    )
    table = solve_table(items)
    print(table)
    if args.out:
        out = Path(args.out)
        with staged_directory(out) as stage:
            write_items(stage, items)
            atomic_write_text(stage / "solve_summary.txt", table + "\n")
            stored = [i.stored for i in items]
            fig_state = next((s for s in stored if s.number == 11), stored[0])
            save_figure(figure_states(fig_state), stage / "figure8_states.png")
            save_figure(figure_inputs(stored), stage / "figure9_inputs.png")
        print(
            f"wrote {len(items)} trajectory files (+ sidecars), solve_summary.txt, "
            f"figure8_states.png (transition {fig_state.number}) and figure9_inputs.png to {out}"
        )
    return 0


def solve_table(items) -> str:
    from rdip.textable import format_table

    rows = []
    for it in items:
        m = it.stored.meta
        v = m["verification"]
        use = v["limit_use_percent"]
        iters = sum(a["iterations"] for a in m["attempts"])
        rows.append(
            (
                m["transition"]["number"],
                f"{m['transition']['start']} -> {m['transition']['end']}",
                f"{m['transition']['T']:.3f}",
                f"{m['transition']['T'] / m.get('catalogue_T', m['transition']['T']):.2f}",
                f"{m['cost']:.2f}",
                iters,
                "cached" if it.from_cache else f"{m['pipeline_wall_time_s']:.2f}",
                m["n_segments"],
                f"{v['dynamics_error_angles_rad']:.1e}",
                f"{v['window_error_rad']:.1e}",
                f"{use['theta']:.1f}",
                f"{use['theta_dot']:.1f}",
                f"{use['u']:.1f}",
                "verified" if v["passed"] else "FAILED",
            )
        )
    return format_table(
        (
            "#",
            "transition",
            "T [s]",
            "T/T_cat",
            "J [rad^2/s^3]",
            "iter",
            "time [s]",
            "N",
            "dyn err [rad]",
            "10ms err [rad]",
            "theta %",
            "thdot %",
            "u %",
            "status",
        ),
        rows,
        left=(0, 1, 13),
    )


# ---- rdip run ------------------------------------------------------------------------------------


def cmd_run(args) -> int:
    from rdip.batch import default_workers
    from rdip.catalogue import load_catalogue
    from rdip.plant import get_profile
    from rdip.runner import run_tour, summary_text, write_run
    from rdip.trajfile import default_cache_dir

    params = _load_params(args.params)
    cat = load_catalogue(args.catalogue)
    try:
        profile = get_profile(args.profile)
    except ValueError as e:
        raise RdipError(str(e)) from None
    settings = _settings_from_args(args)
    cache = None if args.no_cache else Path(args.cache or default_cache_dir())
    workers = args.workers or default_workers()

    def say(msg):
        print(msg, file=sys.stderr, flush=True)

    say(
        f"rdip run: {len(cat)} transitions, profile '{profile.name}', seed {args.seed}, "
        f"parameters {params.content_hash()}"
    )
    res = run_tour(
        params,
        cat,
        profile,
        args.seed,
        settings,
        cache,
        workers,
        continuous_gains=not args.no_continuous_gains,
        progress=say,
        plant_kind=args.plant,
    )
    out = Path(args.out)
    write_run(out, res)
    print(summary_text(res))
    print(
        f"wrote the run record to {out} (experiment.csv, summary.json, figure11_tour.png, "
        f"figure10_gains.png, trajectories, gains, parameters)"
    )
    return 0 if res.success else 1


# ---- rdip montecarlo -----------------------------------------------------------------------------


def cmd_montecarlo(args) -> int:
    import json

    from rdip.batch import solve_transitions
    from rdip.catalogue import load_catalogue
    from rdip.fileio import atomic_write_text, staged_directory
    from rdip.montecarlo import default_workers, run_montecarlo, success_rates
    from rdip.plant import get_profile
    from rdip.plots.experiment import figure_montecarlo
    from rdip.plots.feedforward import save_figure
    from rdip.schedule import build_schedule
    from rdip.textable import format_table
    from rdip.trajfile import default_cache_dir

    if args.trials < 1:
        raise RdipError(f"--trials must be >= 1, got {args.trials}")
    if any(not 0 <= p < 100 for p in args.perturb):
        raise RdipError("--perturb values must be percentages in [0, 100)")
    params = _load_params(args.params)
    cat = load_catalogue(args.catalogue)
    profile = get_profile("rig")
    settings = _settings_from_args(args)
    cache = None if args.no_cache else Path(args.cache or default_cache_dir())
    workers = args.workers or default_workers()

    def say(msg):
        print(msg, file=sys.stderr, flush=True)

    items = solve_transitions(list(cat), params, settings, cache, workers, progress=say)
    trajs = {it.stored.number: it.stored.knots for it in items}
    schedule = build_schedule(cat, trajs, params, quantised=True)
    levels = sorted(set(args.perturb))
    say(
        f"Monte Carlo: {args.trials} tours x {len(levels)} level(s) (+-{levels} %), rig "
        f"sensors and delay, seed {args.seed}, {workers} worker(s)"
    )
    results = run_montecarlo(
        schedule,
        params,
        profile,
        cat.transitions[0].x0,
        levels,
        args.trials,
        args.seed,
        workers,
        progress=say,
        plant=args.plant,
    )
    rates = success_rates(results, levels)
    numbers = [t.number for t in cat]
    rows = [
        [f"+-{p:g} %"]
        + [f"{100 * r:.1f}" for r in rates[i]]
        + [f"{100 * np.mean([r.success.all() for r in results if r.level == p]):.1f}"]
        for i, p in enumerate(levels)
    ]
    table = format_table(["perturbation"] + [str(n) for n in numbers] + ["whole tour"], rows)
    below = [p for i, p in enumerate(levels) if rates[i].min() < 0.95]
    verdict = (
        f"first level where a transition drops below 95 %: +-{below[0]:g} %"
        if below
        else "no transition dropped below 95 % at the levels tried"
    )
    print(f"success rate [%] per transition, {args.trials} tours per level")
    print(table)
    print(verdict)
    if args.out:
        with staged_directory(Path(args.out)) as stage:
            atomic_write_text(stage / "montecarlo.txt", table + "\n" + verdict + "\n")
            doc = {
                "trials": args.trials,
                "levels_percent": levels,
                "seed": args.seed,
                "transitions": numbers,
                "success_rate": rates.tolist(),
                "first_level_below_95_percent": below[0] if below else None,
                "params_hash": params.content_hash(),
                "profile": profile.as_dict(),
            }
            atomic_write_text(stage / "montecarlo.json", json.dumps(doc, indent=1) + "\n")
            lines = ["level,trial,fault," + ",".join(f"ok_{n}" for n in numbers)]
            for r in results:
                lines.append(
                    f"{r.level:g},{r.trial},{json.dumps(r.fault or '')},"
                    + ",".join(str(int(v)) for v in r.success)
                )
            atomic_write_text(stage / "trials.csv", "\n".join(lines) + "\n")
            save_figure(figure_montecarlo(levels, rates), stage / "figure_montecarlo.png")
        print(
            f"wrote montecarlo.txt, montecarlo.json, trials.csv, figure_montecarlo.png to "
            f"{args.out}"
        )
    return 0


# ---- rdip mesh-study ----------------------------------------------------------------------------


def cmd_mesh_study(args) -> int:
    from rdip.catalogue import load_catalogue
    from rdip.guesses import straight_line
    from rdip.ocp import TransitionProblem
    from rdip.trajectory import Trajectory
    from rdip.transcription import get_transcription
    from rdip.verify import collocation_errors, knot_interval_errors, window_error

    params = _load_params(args.params)
    tr = load_catalogue(args.catalogue).get(args.transition)
    problem = TransitionProblem(tr, params)
    try:
        sizes = [int(v) for v in args.N.split(",")]
    except ValueError:
        raise RdipError(f"--N must be a comma-separated list of integers, got {args.N!r}") from None
    if any(n < 2 for n in sizes):
        raise RdipError("--N values must be >= 2")
    rows = []
    for name in args.transcription or ("trapezoidal", "hermite-simpson"):
        tc = get_transcription(name)
        for n in sizes:
            sol = tc.solve(problem, n, straight_line(problem, tc, n))
            traj = Trajectory.from_solution(sol, params)
            if sol.success:
                dyn = float(knot_interval_errors(traj, problem)[:, :3].max())
                coll = float(collocation_errors(traj, problem).max())
                win = window_error(traj.sample(1000.0, params), problem, 0.010)
                figs = f"{sol.energy:.3f} | {dyn:.2e} | {coll:.2e} | {win:.2e}"
            else:
                figs = "- | - | - | -"
            rows.append(
                f"| {name} | {n} | {sol.status} | {sol.iterations} | "
                f"{sol.solve_time:.2f} | {figs} |"
            )
            print(rows[-1], file=sys.stderr)
    print(
        f"Transition {tr.label}, T = {tr.T:g} s, straight-line guess, IPOPT; parameters "
        f"{params.content_hash()}.\n"
    )
    print(
        "| transcription | N | status | iterations | solve time [s] | J | max knot-interval "
        "angle error [rad] | max collocation error | max 10 ms window error [rad] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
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

    p = sub.add_parser(
        "solve",
        help="optimal feedforward trajectories by direct collocation",
        description="Solve the minimum-energy transitions (SPEC.md section 5), "
        "verify every solution independently, refine the mesh until "
        "the dynamics error is below --tol, and write "
        "transition_KK.csv + .json sidecars, solve_summary.txt and "
        "figures 8 and 9 to --out. Solutions are cached by provenance.",
    )
    _add_params(p)
    _add_catalogue(p)
    p.add_argument("--all", action="store_true", help="every transition of the catalogue")
    p.add_argument("--transition", type=int, metavar="K", help="only transition K")
    p.add_argument("--out", metavar="DIR", help="output folder (written completely or not at all)")
    p.add_argument(
        "--sample-rate",
        type=float,
        default=1000.0,
        metavar="HZ",
        help="uniform sample rate of the CSV files (default 1000 Hz, the control rate)",
    )
    p.add_argument(
        "--tol",
        type=float,
        default=5e-5,
        metavar="RAD",
        help="largest angle error over one knot interval (default 5e-5 rad)",
    )
    p.add_argument(
        "--transcription",
        action="append",
        choices=("trapezoidal", "hermite-simpson"),
        help="restrict to these transcriptions (the last one is refined); default: "
        "explore with both, refine with hermite-simpson",
    )
    p.add_argument("--starts", type=int, default=5, help="seeded extra starts per transition")
    p.add_argument("--seed", type=int, default=0, help="seed of the extra starts")
    p.add_argument("--workers", type=int, default=0, help="parallel processes (default: cores)")
    p.add_argument(
        "--cache", metavar="DIR", help="cache folder (default ~/.cache/rdip or $RDIP_CACHE)"
    )
    p.add_argument("--no-cache", action="store_true", help="always solve")
    p.add_argument(
        "--min-time",
        action="store_true",
        help="free T: minimise T + 1e-4 * integral u^2 under the same limits; the "
        "table compares the shortest T with the catalogue's",
    )
    p.add_argument("--verbose", action="store_true", help="log every solver step")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser(
        "hold",
        help="the LQ hold design at each equilibrium",
        description="Print the hold LQR at EP0..EP3: closed-loop poles, damping, "
        "return difference, phase and delay margins, discrete gains.",
    )
    _add_params(p)
    p.set_defaults(func=cmd_hold)

    p = sub.add_parser(
        "run",
        help="the full 12-transition experiment on the simulated rig",
        description="Solve (or take from the cache) the 12 trajectories, design "
        "the hold LQR and TVLQR gains, fly the 65 s tour at 1 kHz on "
        "the simulated rig and write the complete run record to --out "
        "(experiment.csv, summary.json, figures 10 and 11, trajectories, "
        "gains, parameters). Exit code 1 if a transition fails.",
    )
    _add_params(p)
    _add_catalogue(p)
    p.add_argument("--out", metavar="DIR", required=True, help="run folder (complete or absent)")
    p.add_argument("--profile", default="rig", help="plant profile: rig (default) or ideal")
    p.add_argument("--seed", type=int, default=1, help="seed of the plant's parameter mismatch")
    p.add_argument(
        "--no-continuous-gains",
        action="store_true",
        help="skip the continuous Riccati integration (used only for comparison)",
    )
    _add_tour_options(p)
    p.set_defaults(func=cmd_run, seed_solver=0)

    p = sub.add_parser(
        "montecarlo",
        help="robustness: seeded tours with perturbed parameters",
        description="Run N seeded 65 s tours per perturbation level with every "
        "physical parameter of the simulated rig drawn uniformly "
        "within +-P %, rig sensors and delay on; print and write the "
        "success rate per transition (table, JSON, per-trial CSV, "
        "heat map).",
    )
    _add_params(p)
    _add_catalogue(p)
    p.add_argument("--trials", type=int, default=100, help="tours per level (default 100)")
    p.add_argument(
        "--perturb",
        type=float,
        nargs="+",
        default=[5.0],
        metavar="P",
        help="perturbation level(s) in percent (default 5)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", metavar="DIR", help="output folder")
    _add_tour_options(p)
    p.set_defaults(func=cmd_montecarlo, seed_solver=0)

    p = sub.add_parser(
        "mesh-study",
        help="cost and error of one transition versus N",
        description="Solve one transition from the straight-line guess on several "
        "meshes and print a Markdown table of cost, dynamics error, "
        "collocation error and 10 ms window error (docs/feedforward.md).",
    )
    _add_params(p)
    _add_catalogue(p)
    p.add_argument("--transition", type=int, default=11, metavar="K")
    p.add_argument("--N", default="25,50,100,200,400", help="comma-separated segment counts")
    p.add_argument("--transcription", action="append", choices=("trapezoidal", "hermite-simpson"))
    p.set_defaults(func=cmd_mesh_study)
    from rdip.cli_animate import register as register_animate
    from rdip.cli_export import register as register_export
    from rdip.cli_identify import register as register_identify

    register_identify(sub)
    register_export(sub)
    register_animate(sub)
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
