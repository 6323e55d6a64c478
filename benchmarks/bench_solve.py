"""Benchmark: solve and verify all 12 transitions from a cold start, against a plain baseline,
for the paper's rig and for a rig whose every parameter is 10 % off (benchmarks/off_rig.py).

Each run is a fresh Python process (cold: no compiled NLP, no cache); the runs alternate in
each repetition (baseline, pipeline; paper's rig, 10 %-off rig), so that the load of a shared
machine falls on all of them alike. Reported, per rig: median wall time and median CPU time (the
process and its workers; steadier than wall time when other jobs share the cores) of
  baseline  plain Hermite-Simpson, N = 100, straight-line guess, one solve per transition, no
            verification, no refinement (what a first CasADi + IPOPT script does; it misses the
            1 kHz accuracy target);
  pipeline  `rdip solve --all --no-cache --search full --workers 2` (exploration, multi-start,
            polish, refinement to the 1 kHz accuracy target, independent verification, reverse
            pass; the library of verified motions not used: benchmarks/bench_library.py);
their ratio, how many transitions each solved (the pipeline: verified), and each pipeline cost
against the reference: the costs of the pipeline before the speed work (commit f31d0d2, the
same command; goal: each within +0.5 %).

    python benchmarks/bench_solve.py --repeats 3
    python benchmarks/bench_solve.py --min-time     # goal 2: shortest times against the targets
    python benchmarks/bench_solve.py --min-time-from DIR   # the same from `rdip solve --all
                                                           # --min-time --out DIR`
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from off_rig import off_rig

# `rdip solve --all --no-cache` at commit f31d0d2 (before the speed work), J [rad^2/s^3].
REFERENCE = {
    "paper": {
        1: 477.19, 2: 347.97, 3: 513.81, 4: 1672.45, 5: 506.77, 6: 461.28,
        7: 492.40, 8: 487.70, 9: 764.12, 10: 991.96, 11: 610.30, 12: 610.17,
    },
    "10 % off": {
        1: 417.73, 2: 223.31, 3: 326.08, 4: 1537.74, 5: 260.33, 6: 559.12,
        7: 777.67, 8: 474.66, 9: 793.89, 10: 855.96, 11: 519.36, 12: 519.21,
    },
}  # fmt: skip
COST_SLACK = 0.005  # goal 1: each cost within +0.5 % of the reference
# Goal 2: the best known minimum times [s] of transitions 1-12 (paper's rig).
MIN_TIME_TARGETS = (
    1.395,
    1.175,
    1.132,
    1.078,
    1.175,
    1.263,
    1.154,
    1.395,
    1.294,
    1.293,
    1.484,
    1.480,
)

BASELINE = r"""
import json, sys, time
from rdip.core.params import Params
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.guesses import straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.transcription import get_transcription
t0 = time.perf_counter()
params = Params.from_toml(sys.argv[1])
hs = get_transcription("hermite-simpson")
ok, costs = 0, {}
for tr in load_catalogue():
    prob = TransitionProblem(tr, params)
    sol = hs.solve(prob, 100, straight_line(prob, hs, 100))
    ok += sol.success
    costs[tr.number] = sol.energy if sol.success else None
print(json.dumps({"wall": time.perf_counter() - t0, "ok": ok, "costs": costs}))
"""

PIPELINE = r"""
import json, sys, time
from rdip.core.params import Params
from rdip.feedforward.batch import solve_transitions
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings
t0 = time.perf_counter()
params = Params.from_toml(sys.argv[1])
workers, min_time = int(sys.argv[2]), sys.argv[3] == "min-time"
search = sys.argv[4] if len(sys.argv) > 4 else "full"
items = solve_transitions(list(load_catalogue()), params, SolverSettings(search=search), None,
                          workers, progress=lambda m: None, min_time=min_time)
print(json.dumps({
    "wall": time.perf_counter() - t0,
    "ok": sum(i.stored.meta["verification"]["passed"] for i in items),
    "costs": {i.stored.number: i.stored.meta["energy"] for i in items},
    "T": {i.stored.number: i.stored.knots.T for i in items},
    "paths": {i.stored.number: (i.source if i.from_cache else
              i.stored.meta.get("path", {}).get("search", "full")) for i in items},
}))
"""


def run(code: str, *args: str) -> dict:
    """One cold process; its wall time as it measured it, its CPU time (with its workers)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, check=True
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["cpu"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return res


def rigs(tmp: Path) -> dict[str, str]:
    from rdip.core.params import Params

    files = {"paper": tmp / "paper.toml", "10 % off": tmp / "off.toml"}
    Params().to_toml(files["paper"])
    off_rig().to_toml(files["10 % off"])
    return {k: str(v) for k, v in files.items()}


def solve_goal(repeats: int, workers: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        files = rigs(Path(tmp))
        runs = {(rig, kind): [] for rig in files for kind in ("baseline", "pipeline")}
        for i in range(repeats):
            for rig, path in files.items():
                for kind in ("baseline", "pipeline"):
                    r = (
                        run(BASELINE, path)
                        if kind == "baseline"
                        else run(PIPELINE, path, str(workers), "fixed")
                    )
                    runs[rig, kind].append(r)
                    print(
                        f"  {rig}, {kind} run {i + 1}/{repeats}: {r['wall']:.2f} s wall, "
                        f"{r['cpu']:.1f} s CPU ({r['ok']}/12)",
                        file=sys.stderr,
                        flush=True,
                    )
    print("\n| rig | run | median wall [s] | median CPU [s] | solved | wall ratio | CPU ratio |")
    print("|---|---|---|---|---|---|---|")
    for rig in files:
        base, pipe = runs[rig, "baseline"], runs[rig, "pipeline"]
        bw, bc = _median(base, "wall"), _median(base, "cpu")
        for _kind, rs, what in (
            ("baseline", base, "plain HS N=100, straight line, not verified"),
            ("pipeline", pipe, f"`rdip solve --all --no-cache --search full --workers {workers}`, verified"),
        ):
            w, c = _median(rs, "wall"), _median(rs, "cpu")
            print(
                f"| {rig} | {what} | {w:.2f} | {c:.1f} | {rs[-1]['ok']}/12 | {w / bw:.2f} | "
                f"{c / bc:.2f} |"
            )
    for rig in files:
        costs = runs[rig, "pipeline"][-1]["costs"]
        ref = REFERENCE[rig]
        excess = {k: costs[str(k)] / ref[k] - 1 for k in ref}
        worst = max(excess, key=excess.get)
        print(f"\n{rig} rig: pipeline J against the reference (commit f31d0d2)")
        print("| # | reference J | J | change |")
        print("|---|---|---|---|")
        for k in ref:
            print(f"| {k} | {ref[k]:.2f} | {costs[str(k)]:.2f} | {100 * excess[k]:+.2f} % |")
        print(
            f"largest change {100 * excess[worst]:+.2f} % (transition {worst}): "
            f"{'within' if excess[worst] <= COST_SLACK else 'NOT within'} +{100 * COST_SLACK:g} %"
        )


def min_time_goal(workers: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = rigs(Path(tmp))["paper"]
        r = run(PIPELINE, path, str(workers), "min-time")
    print(
        f"\n`rdip solve --all --min-time --no-cache --workers {workers}`: {r['wall']:.1f} s wall, "
        f"{r['cpu']:.1f} s CPU, {r['ok']}/12 verified"
    )
    min_time_table({int(k): T for k, T in r["T"].items()}, {int(k): True for k in r["T"]})


def min_time_from(folder: Path) -> None:
    """The target table of a `rdip solve --all --min-time --out DIR` folder (its sidecars)."""
    from rdip.feedforward.files import csv_name, read_trajectory

    T, ok = {}, {}
    for k in range(1, len(MIN_TIME_TARGETS) + 1):
        stored = read_trajectory(folder / csv_name(k))
        T[k], ok[k] = stored.knots.T, stored.meta["verification"]["passed"]
    min_time_table(T, ok)


def min_time_table(T: dict[int, float], verified: dict[int, bool]) -> None:
    print("\n| # | target T [s] | reached T [s] | reached - target [ms] | verified |")
    print("|---|---|---|---|---|")
    met = 0
    for k, target in enumerate(MIN_TIME_TARGETS, start=1):
        met += T[k] <= target and verified[k]
        print(
            f"| {k} | {target:.3f} | {T[k]:.5f} | {1e3 * (T[k] - target):+.2f} | "
            f"{'yes' if verified[k] else 'NO'} |"
        )
    print(f"\n{met}/12 verified and at or below the target")


def _median(rs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--min-time", action="store_true", help="goal 2 instead: minimum times")
    ap.add_argument("--min-time-from", metavar="DIR", help="goal 2 from a solve folder")
    args = ap.parse_args()
    t0 = time.perf_counter()
    if args.min_time_from:
        min_time_from(Path(args.min_time_from))
    elif args.min_time:
        min_time_goal(args.workers)
    else:
        solve_goal(args.repeats, args.workers)
    print(f"\n(benchmark took {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
