"""Benchmark: solve and verify all 12 transitions from a cold start, against a plain baseline.

Each repetition runs in a fresh Python process (cold: no compiled NLP, no cache). Reported:
median wall time over --repeats runs of
  baseline  plain Hermite-Simpson, N = 100, straight-line guess, one solve per transition,
            no verification, no refinement (what a first CasADi + IPOPT script does);
  pipeline  `rdip solve --all --no-cache` (exploration, multi-start, polish, refinement to the
            1 kHz accuracy target, independent verification), with --workers 1 and 2;
  single    the pipeline on each transition alone (one worker).
and the ratio pipeline / baseline measured in the same script.

    python benchmarks/bench_solve.py --repeats 5
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

BASELINE = r"""
import json, time
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.guesses import straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.transcription import get_transcription
t0 = time.perf_counter()
hs = get_transcription("hermite-simpson")
ok, costs = 0, {}
for tr in load_catalogue():
    prob = TransitionProblem(tr)
    sol = hs.solve(prob, 100, straight_line(prob, hs, 100))
    ok += sol.success
    costs[tr.number] = round(sol.energy, 2) if sol.success else None
print(json.dumps({"wall": time.perf_counter() - t0, "ok": ok, "costs": costs}))
"""

PIPELINE = r"""
import json, sys, time
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.core.params import Params
workers, only = int(sys.argv[1]), sys.argv[2]
cat = load_catalogue()
trs = list(cat) if only == "all" else [cat.get(int(only))]
t0 = time.perf_counter()
items = solve_transitions(trs, Params(), SolverSettings(), None, workers, progress=lambda m: None)
print(json.dumps({"wall": time.perf_counter() - t0, "ok": len(items),
                  "costs": {i.stored.number: round(i.stored.cost, 2) for i in items}}))
"""


def run(code: str, *args: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def median_of(label: str, repeats: int, code: str, *args: str) -> dict:
    walls, last = [], None
    for i in range(repeats):
        last = run(code, *args)
        walls.append(last["wall"])
        print(
            f"  {label} run {i + 1}/{repeats}: {last['wall']:.2f} s ({last['ok']}/12 ok)",
            file=sys.stderr,
            flush=True,
        )
    return {
        "median": statistics.median(walls),
        "runs": walls,
        "ok": last["ok"],
        "costs": last["costs"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--singles", action="store_true", help="also time each transition alone")
    args = ap.parse_args()
    t0 = time.perf_counter()
    base = median_of("baseline", args.repeats, BASELINE)
    pipe1 = median_of("pipeline, 1 worker", args.repeats, PIPELINE, "1", "all")
    pipe2 = median_of("pipeline, 2 workers", args.repeats, PIPELINE, "2", "all")
    print("\n| run | median wall [s] | solved | ratio to baseline |")
    print("|---|---|---|---|")
    print(
        f"| baseline: plain HS N=100, straight line, no verification | {base['median']:.2f} | "
        f"{base['ok']}/12 | 1.00 |"
    )
    for name, r in (("pipeline, 1 worker", pipe1), ("pipeline, 2 workers", pipe2)):
        print(
            f"| {name} (verified, refined) | {r['median']:.2f} | {r['ok']}/12 verified | "
            f"{r['median'] / base['median']:.2f} |"
        )
    print("\n| # | baseline J (unverified) | pipeline J (verified) |")
    print("|---|---|---|")
    for k in range(1, 13):
        print(f"| {k} | {base['costs'].get(str(k))} | {pipe2['costs'].get(str(k))} |")
    if args.singles:
        print("\n| # | pipeline alone, median wall [s] |")
        print("|---|---|")
        for k in range(1, 13):
            r = median_of(f"transition {k}", args.repeats, PIPELINE, "1", str(k))
            print(f"| {k} | {r['median']:.2f} |")
    print(f"\n(benchmark took {time.perf_counter() - t0:.0f} s; {args.repeats} repeats)")


if __name__ == "__main__":
    main()
