"""Where `rdip solve --all --no-cache` spends its time: every IPOPT call of the batch timed, in
one process (one worker, so that each call's CPU time is its own), grouped by pass, transcription,
mesh and outcome; and whether the coarse starts that end infeasible could be stopped early.

The early-stop question: a rule "stop a cold coarse start at iteration K when its primal
infeasibility is above X" keeps every answer only if X is above that of every start that goes on
to converge. For K = 25 ... 200 it prints that X (the largest infeasibility, at iteration K, of
the starts that converge) and the CPU the rule would save on the starts that fail. Prints
Markdown.

    python benchmarks/profile_solve.py            # the paper's rig
    python benchmarks/profile_solve.py --off      # the 10 %-off rig (benchmarks/off_rig.py)
"""

from __future__ import annotations

import argparse
import collections
import time

from off_rig import off_rig

import rdip.feedforward.batch as batch
import rdip.feedforward.transcription as transcription
from rdip.core.params import Params
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings

COARSE_MAX = 60  # segments: the exploration mesh (N = 50) and no rung of the ladder
CHECKPOINTS = (25, 50, 75, 100, 150, 200)


def record_calls() -> list[dict]:
    """Wrap Transcription.solve and the batch's job function; returns the list each call is
    appended to (transition, pass, transcription, N, warm, iterations, CPU [s], outcome, and
    the primal infeasibility per iteration of coarse solves)."""
    calls: list[dict] = []
    current = {"number": None, "reverse": False}
    solve, solve_one = transcription.Transcription.solve, batch._solve_one

    def timed_solve(self, problem, n_segments, guess, T_guess=None, max_iter=3000,
                    backoff=1e-4, warm=False, expand=None):  # fmt: skip
        t0 = time.process_time()
        sol = solve(self, problem, n_segments, guess, T_guess, max_iter, backoff, warm, expand)
        cpu = time.process_time() - t0
        nlp = self.nlp(n_segments, problem.limited_states(), problem.f, expand, problem.free_time)
        history = nlp.solver(max_iter, warm).stats().get("iterations", {})
        calls.append(
            {
                **current,
                "transcription": self.name,
                "coarse": n_segments <= COARSE_MAX,
                "warm": warm,
                "iterations": sol.iterations,
                "cpu": cpu,
                "success": sol.success,
                "inf_pr": [float(v) for v in history.get("inf_pr", [])],
            }
        )
        return sol

    def tagged(job):
        current.update(number=job.transition.number, reverse=bool(job.guesses))
        return solve_one(job)

    transcription.Transcription.solve = timed_solve
    batch._solve_one = tagged
    return calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--off", action="store_true", help="the 10 %%-off rig")
    args = ap.parse_args()
    params = off_rig() if args.off else Params()
    calls = record_calls()
    t0, w0 = time.process_time(), time.perf_counter()
    batch.solve_transitions(
        list(load_catalogue()), params, SolverSettings(), None, 1, progress=lambda m: None
    )
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    ipopt = sum(c["cpu"] for c in calls)
    rig = "10 % off" if args.off else "paper"
    print(f"rig: {rig}; the batch in one process: {wall:.1f} s wall, {cpu:.1f} s CPU, of which")
    print(f"{len(calls)} IPOPT calls {ipopt:.1f} s\n")
    print("| pass | transcription | mesh | start | outcome | solves | iterations | CPU [s] |")
    print("|---|---|---|---|---|---|---|---|")
    parts = collections.defaultdict(lambda: [0, 0, 0.0])
    for c in calls:
        key = (
            "reverse" if c["reverse"] else "first",
            c["transcription"],
            "coarse" if c["coarse"] else "fine",
            "warm" if c["warm"] else "cold",
            "converged" if c["success"] else "failed",
        )
        part = parts[key]
        part[0], part[1], part[2] = part[0] + 1, part[1] + c["iterations"], part[2] + c["cpu"]
    for key, (n, it, t) in sorted(parts.items(), key=lambda kv: -kv[1][2]):
        print(f"| {' | '.join(key)} | {n} | {it} | {t:.1f} |")
    cold = [c for c in calls if c["coarse"] and not c["warm"] and c["inf_pr"]]
    failed = [c for c in cold if not c["success"]]
    print(
        f"\ncold coarse starts that fail: {len(failed)}, {sum(c['cpu'] for c in failed):.1f} s "
        f"CPU ({100 * sum(c['cpu'] for c in failed) / ipopt:.0f} % of IPOPT's)\n"
    )
    print("| K | converging starts still running | their largest inf_pr at K | failing starts "
          "above it | CPU the rule saves [s] |")  # fmt: skip
    print("|---|---|---|---|---|")
    for k in CHECKPOINTS:
        alive = [c["inf_pr"][k] for c in cold if c["success"] and len(c["inf_pr"]) > k]
        x = max(alive, default=0.0)
        stopped = [c for c in failed if len(c["inf_pr"]) > k and c["inf_pr"][k] > x]
        saved = sum((c["iterations"] - k) / c["iterations"] * c["cpu"] for c in stopped)
        print(f"| {k} | {len(alive)} | {x:.3g} | {len(stopped)} | {saved:.1f} |")


if __name__ == "__main__":
    main()
