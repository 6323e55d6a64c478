"""Peer benchmark (issue 13): Drake's DirectCollocation + IPOPT on the same 12 transitions as
`rdip solve --all --no-cache --search full`, side by side, for the paper's rig and for the 10 %-off rig
(benchmarks/off_rig.py). Needs pydrake (`pip install drake`); without it, says so and exits 0.

The Drake problem is rdip's (rdip.feedforward.problem): the catalogue's boundary states and
duration T, the limits on |theta|, |theta_dot|, |u|, the objective integral_0^T u^2 dt, and
rdip's one model (rdip.core.model, translated from its CasADi algorithm by
benchmarks/drake_model.py; the check against rdip is printed). Drake transcribes it its own
way: N = 101 knots (fixed, equal steps T / 100), u first-order hold, x the cubic Hermite of its
knot values and rates, collocated at the segment midpoints; the limits at the knots only; the cost the exact
integral of the first-order-hold u^2; straight-line guess
(x linear between the boundary states, u = 0); IPOPT with Drake's options (limited-memory
Hessian: Drake passes no second derivatives; IPOPT's tol 1e-8). One solve per transition, no
refinement, as in the issue's measurement.

Each run is a fresh process (cold); the runs alternate in each repetition (per rig: the plain
baseline of bench_solve.py, `rdip solve --all --no-cache --search full --workers 2` as bench_solve.py runs it,
Drake), so the load of a shared machine falls on all alike. Reported, per rig: median wall and
CPU time (the process and its workers), solved counts, the ratio rdip / Drake, and per
transition the costs and the Drake solution's accuracy by rdip.feedforward.verify (limits
between the knots, knot-interval error, 10 ms window error of its 1 kHz samples against rdip's
1e-4 rad target).

    python benchmarks/bench_drake.py --repeats 3 [--save runs.json]

Drake installs from PyPI into any venv that has rdip (`pip install drake`, ~42 MB wheel); to
keep the project's venv clean: `python -m venv /tmp/drakevenv && /tmp/drakevenv/bin/pip
install drake -e .`, then run the script with /tmp/drakevenv/bin/python.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from itertools import pairwise
from pathlib import Path

import numpy as np
from bench_solve import BASELINE, PIPELINE, _median, rigs, run

from rdip.core.hardware import SAMPLE_RATE
from rdip.core.params import Params
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.verify import Tolerances, verify, window_error

N_KNOTS = 101
KINDS = ("baseline", "pipeline", "drake")
# The child imports (rdip, pydrake, the translator) before its clock starts, as bench_solve's
# children do; the model's translation and the programs' building are timed.
DRAKE = r"""
import json, sys, time
sys.path.insert(0, sys.argv[2])
import bench_drake, drake_model, pydrake.planning, pydrake.solvers, pydrake.trajectories
t0 = time.perf_counter()
res = bench_drake.solve_catalogue(sys.argv[1], int(sys.argv[3]))
res["wall"] = time.perf_counter() - t0
print(json.dumps(res))
"""


def have_drake() -> bool:
    try:
        import pydrake.planning  # noqa: F401
    except ImportError:
        return False
    return True


# -- the Drake side (runs in the child) ---------------------------------------------------------
def solve_catalogue(params_file: str, n_knots: int) -> dict:
    """All transitions of the built-in catalogue with Drake, on the rig of `params_file`.

    Returns {"ok": solved count, "costs": {number: J [rad^2/s^3] or None}, "status": {number:
    IPOPT status}, "knots": {number: {"t": (N,) [s], "x": (N, 7), "u": (N,) [rad/s^2]}}}.
    """
    from drake_model import rdip_system  # pydrake: only where Drake runs

    params = Params.from_toml(params_file)
    system = rdip_system(params)
    context = system.CreateDefaultContext()
    res = {"ok": 0, "costs": {}, "status": {}, "knots": {}}
    for tr in load_catalogue():
        sol = solve_drake(system, context, TransitionProblem(tr, params), n_knots)
        res["ok"] += sol["success"]
        res["costs"][tr.number] = sol["cost"] if sol["success"] else None
        res["status"][tr.number] = sol["status"]
        res["knots"][tr.number] = sol["knots"]
    return res


def solve_drake(system, context, problem, n_knots: int) -> dict:
    """One transition with DirectCollocation + IPOPT from the straight line.

    Returns {"success", "status", "cost" (the optimal J), "knots" (as in solve_catalogue)}.
    """
    from pydrake.planning import DirectCollocation
    from pydrake.solvers import IpoptSolver
    from pydrake.trajectories import PiecewisePolynomial

    h = problem.T / (n_knots - 1)
    dircol = DirectCollocation(system, context, n_knots, h, h)  # equal steps: T fixed
    prog = dircol.prog()
    prog.AddBoundingBoxConstraint(problem.x0, problem.x0, dircol.initial_state())
    prog.AddBoundingBoxConstraint(problem.xT, problem.xT, dircol.final_state())
    lo, hi = problem.state_bounds()
    limited = list(problem.limited_states())
    u_max = problem.limits.u_max
    for k in range(n_knots):
        prog.AddBoundingBoxConstraint(lo[limited], hi[limited], dircol.state(k)[limited])
        prog.AddBoundingBoxConstraint(-u_max, u_max, dircol.input(k))
    # integral of u^2 for u linear on each segment: h/3 (u_k^2 + u_k u_k+1 + u_k+1^2), the
    # exact cost of Drake's own input interpolant (AddRunningCost would take the trapezoid).
    u = [dircol.input(k)[0] for k in range(n_knots)]
    cost = sum(h / 3 * (a * a + a * b + b * b) for a, b in pairwise(u))
    prog.AddQuadraticCost(cost, is_convex=True)
    ends = [0.0, problem.T]
    dircol.SetInitialTrajectory(
        PiecewisePolynomial.FirstOrderHold(ends, np.zeros((1, 2))),
        PiecewisePolynomial.FirstOrderHold(ends, np.column_stack([problem.x0, problem.xT])),
    )
    result = IpoptSolver().Solve(prog)
    return {
        "success": bool(result.is_success()),
        "status": result.get_solver_details().ConvertStatusToString(),
        "cost": float(result.get_optimal_cost()),
        "knots": {
            "t": dircol.GetSampleTimes(result).tolist(),
            "x": dircol.GetStateSamples(result).T.tolist(),
            "u": dircol.GetInputSamples(result)[0].tolist(),
        },
    }


# -- checks of the Drake solutions (in the parent) ----------------------------------------------
def check_model(files: dict[str, str]) -> None:
    """Print the translated dynamics' agreement with rdip's on each rig."""
    from drake_model import dynamics_check, rdip_system

    for rig, path in files.items():
        params = Params.from_toml(path)
        f_err, jac_err = dynamics_check(rdip_system(params), params)
        print(
            f"{rig} rig, Drake model vs rdip at 200 random (x, u): xdot {f_err:.1e}, "
            f"[A B] (Drake AutoDiffXd) {jac_err:.1e} (relative to max(1, |rdip|))"
        )


def accuracy(params_file: str, number: int, knots: dict) -> dict:
    """rdip's checks of one Drake solution on Drake's own interpolant (x the cubic Hermite of
    the knot values and the model's rates there, u linear: rdip's Hermite-Simpson kind with
    the midpoint u the mean). Returns the largest limit use [%] between the knots, the
    knot-interval angle error [rad], the 10 ms window error of its 1 kHz samples [rad], and
    the names of the checks of rdip.feedforward.verify it fails (window included)."""
    params = Params.from_toml(params_file)
    problem = TransitionProblem(load_catalogue().get(number), params)
    t, x, u = (np.asarray(knots[k], float) for k in ("t", "x", "u"))
    traj = Trajectory.from_knots("hermite-simpson", t, x, u, params, u_mid=(u[:-1] + u[1:]) / 2)
    tol = Tolerances()
    v = verify(traj, problem, tol)
    # verify skips the window check once another has failed; here it is the figure wanted.
    win = window_error(traj.sample(SAMPLE_RATE, params), problem, tol.window)
    failed = sorted(
        {f.check.value for f in v.failures} | ({"window"} if win > tol.window_tol else set())
    )
    return {
        "limit_use": max(v.limit_use.values()),
        "knot_error": v.dynamics_error_angles,
        "window_error": win,
        "failed": failed,
    }


# -- the benchmark ------------------------------------------------------------------------------
def bench(repeats: int, workers: int, n_knots: int, save: str | None) -> None:
    """Run, check and print; `save`: also write every run and check there (JSON)."""
    here = str(Path(__file__).resolve().parent)
    with tempfile.TemporaryDirectory() as tmp:
        files = rigs(Path(tmp))
        check_model(files)
        commands = {
            "baseline": (BASELINE,),
            "pipeline": (PIPELINE, str(workers), "fixed"),
            "drake": (DRAKE, here, str(n_knots)),
        }
        runs = {(rig, kind): [] for rig in files for kind in KINDS}
        for i in range(repeats):
            for rig, path in files.items():
                line = []
                for kind in KINDS:
                    code, *args = commands[kind]
                    r = run(code, path, *args)
                    runs[rig, kind].append(r)
                    line.append(f"{kind} {r['wall']:.1f} s / {r['cpu']:.1f} s CPU ({r['ok']}/12)")
                print(
                    f"  {rig}, run {i + 1}/{repeats}: {'; '.join(line)}",
                    file=sys.stderr,
                )
        checks = {
            rig: {
                int(n): accuracy(path, int(n), kn)
                for n, kn in runs[rig, "drake"][-1]["knots"].items()
            }
            for rig, path in files.items()
        }
    if save:
        record = {"runs": {f"{r} / {k}": v for (r, k), v in runs.items()}, "checks": checks}
        Path(save).write_text(json.dumps(record))
    timing_table(runs, files, workers, n_knots)
    for rig in files:
        cost_table(rig, runs, checks[rig], n_knots)


def timing_table(runs: dict, files: dict, workers: int, n_knots: int) -> None:
    what = {
        "baseline": "plain HS N=100, straight line, not verified",
        "pipeline": f"`rdip solve --all --no-cache --search full --workers {workers}`, verified",
        "drake": f"Drake DirectCollocation + IPOPT, N={n_knots}, straight line, not refined",
    }
    print(
        "\n| rig | run | median wall [s] | median CPU [s] | solved | wall / Drake | CPU / Drake |"
    )
    print("|---|---|---|---|---|---|---|")
    for rig in files:
        dw, dc = _median(runs[rig, "drake"], "wall"), _median(runs[rig, "drake"], "cpu")
        for kind in KINDS:
            rs = runs[rig, kind]
            w, c = _median(rs, "wall"), _median(rs, "cpu")
            print(
                f"| {rig} | {what[kind]} | {w:.2f} | {c:.1f} | {rs[-1]['ok']}/12 | {w / dw:.2f} | "
                f"{c / dc:.2f} |"
            )
    for rig in files:
        p, d = runs[rig, "pipeline"], runs[rig, "drake"]
        print(
            f"\n{rig} rig: ratio rdip / Drake = {_median(p, 'wall') / _median(d, 'wall'):.2f} "
            f"(wall), {_median(p, 'cpu') / _median(d, 'cpu'):.2f} (CPU)"
        )


def cost_table(rig: str, runs: dict, checks: dict, n_knots: int) -> None:
    """Per transition: the costs of the three runs (their last repetition) and the Drake
    solution's figures from `accuracy`."""
    base, pipe, drake = (runs[rig, kind][-1] for kind in KINDS)
    print(f"\n{rig} rig: J [rad^2/s^3]; the Drake solutions checked by rdip.feedforward.verify")
    print(
        "| # | rdip J (verified) | plain HS N=100 J | Drake J | Drake / rdip - 1 | Drake IPOPT | "
        "limit use [%] | knot-interval error [rad] | 10 ms window error [rad] | fails |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    n_window = n_verified = 0
    for n, chk in checks.items():
        J, Jb, Jd = (r["costs"][str(n)] for r in (pipe, base, drake))
        solved = Jd is not None
        n_window += solved and "window" not in chk["failed"]
        n_verified += solved and not chk["failed"]
        print(
            f"| {n} | {J:.2f} | {_cost(Jb)} | {_cost(Jd)} | "
            f"{f'{100 * (Jd / J - 1):+.2f} %' if solved else ''} | {drake['status'][str(n)]} | "
            f"{chk['limit_use']:.3f} | {chk['knot_error']:.1e} | {chk['window_error']:.1e} | "
            f"{', '.join(chk['failed']) or 'none'} |"
        )
    print(
        f"Drake at N = {n_knots}: {drake['ok']}/12 solved; {n_window}/12 meet rdip's 1 kHz "
        f"target (10 ms window error <= 1e-4 rad), {n_verified}/12 pass all of rdip's checks "
        f"(rdip: {pipe['ok']}/12 verified)"
    )


def _cost(J: float | None) -> str:
    return "failed" if J is None else f"{J:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--knots", type=int, default=N_KNOTS, help="Drake's knot count N")
    ap.add_argument("--save", metavar="FILE", help="also write the runs and checks (JSON)")
    args = ap.parse_args()
    if not have_drake():
        print("pydrake is not installed: `pip install drake` to run this benchmark; skipped")
        return
    t0 = time.perf_counter()
    bench(args.repeats, args.workers, args.knots, args.save)
    print(f"\n(benchmark took {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
