"""Benchmark: the library path, the full search and Drake on the same 12 problems, for the
paper's rig and for rigs off by 5, 10 and 15 %, in one run.

Per rig, each a cold process (no compiled NLP, no solve cache; the runs alternate, so that a
shared machine's load falls on all alike):
  library  `rdip solve --all --no-cache --workers W` (--search auto, the default: the shipped
           library's exact motions where it holds them, else its nearest motions continued, the
           full search only where no continuation verifies);
  full     the same with --search full (the multi-start search alone);
  drake    Drake's DirectCollocation + IPOPT, N = 101, straight-line guess, one solve per
           transition, not refined (benchmarks/bench_drake.py; only when pydrake imports).
Reported per rig: wall and CPU time [s], verified counts, library / Drake and full / Drake
wall ratios, and per transition the library's energy against the full search's: how many are
within +0.5 % of it, the largest excess, and each path's largest excess over the best of both.

The rigs: `benchmarks/off_rig.py` (every parameter 10 % off, seeded signs) and one rig per level
of `LEVELS` drawn uniformly up to that level (`rdip.rig.plant.perturbed_params`, seeds
[BENCH_SEED, i]); none is a rig the shipped library was built on (its neighbouring rigs use
rdip.feedforward.library_build.EXPLORE_SEED).

    python benchmarks/bench_library.py [--repeats 1] [--workers 2] [--save runs.json]

Drake installs from PyPI (`pip install drake`); to keep the project's venv clean:
`python -m venv /tmp/drakevenv && /tmp/drakevenv/bin/pip install drake -e .`, then run this
script with /tmp/drakevenv/bin/python.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

import numpy as np
from bench_solve import PIPELINE, run
from off_rig import off_rig

from rdip.core.params import Params
from rdip.rig.plant import perturbed_params

BENCH_SEED = 9103
LEVELS = (0.05, 0.10, 0.15)
SLACK = 0.005  # the aim: each library energy <= the full search's + 0.5 %
PATHS = ("library", "full", "drake")


def rig_files(tmp: Path) -> dict[str, str]:
    rigs = {"paper": Params(), "10 % off (off_rig.py)": off_rig()}
    for i, level in enumerate(LEVELS):
        rigs[f"up to {100 * level:.0f} % off"] = perturbed_params(
            Params(), level, np.random.default_rng([BENCH_SEED, i])
        )
    files = {}
    for j, (name, p) in enumerate(rigs.items()):
        files[name] = str(tmp / f"rig{j}.toml")
        p.to_toml(files[name])
    return files


def have_drake() -> bool:
    try:
        import pydrake.planning  # noqa: F401
    except ImportError:
        return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--save", help="write every run (JSON) there")
    a = ap.parse_args()
    here = str(Path(__file__).resolve().parent)
    drake = have_drake()
    if not drake:
        print("pydrake is not installed: Drake's column is left out (pip install drake)")
    with tempfile.TemporaryDirectory() as tmp:
        files = rig_files(Path(tmp))
        commands = {
            "library": (PIPELINE, str(a.workers), "fixed", "auto"),
            "full": (PIPELINE, str(a.workers), "fixed", "full"),
        }
        if drake:
            from bench_drake import DRAKE, N_KNOTS

            commands["drake"] = (DRAKE, here, str(N_KNOTS))
        runs = {(rig, k): [] for rig in files for k in commands}
        for i in range(a.repeats):
            for rig, path in files.items():
                for kind, (code, *args) in commands.items():
                    r = run(code, path, *args)
                    runs[rig, kind].append(r)
                    print(
                        f"  {rig}, run {i + 1}/{a.repeats}: {kind} {r['wall']:.1f} s wall, "
                        f"{r['cpu']:.1f} s CPU, {r['ok']}/12",
                        flush=True,
                    )
    report(runs, files, commands)
    if a.save:
        Path(a.save).write_text(
            json.dumps({f"{r} | {k}": v for (r, k), v in runs.items()}, indent=1)
        )


def _med(rs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rs)


def report(runs: dict, files: dict, commands: dict) -> None:
    print(
        "\n| rig | path | wall [s] | CPU [s] | verified | wall / Drake | energies <= full + 0.5 % "
        "| largest excess over full | largest excess over the best of both |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for rig in files:
        lib, full = runs[rig, "library"][0]["costs"], runs[rig, "full"][0]["costs"]
        best = {n: min(lib[n], full[n]) for n in lib}
        drake_wall = _med(runs[rig, "drake"], "wall") if "drake" in commands else None
        for kind in commands:
            rs = runs[rig, kind]
            wall, cpu = _med(rs, "wall"), _med(rs, "cpu")
            ratio = f"{wall / drake_wall:.2f}" if drake_wall else "-"
            if kind == "drake":
                within = excess = over_best = "-"
            else:
                c = rs[0]["costs"]
                ex = {n: c[n] / full[n] - 1 for n in c}
                within = f"{sum(v <= SLACK for v in ex.values())}/12"
                worst = max(ex, key=ex.get)
                excess = f"{100 * ex[worst]:+.1f} % (transition {worst})"
                ob = {n: c[n] / best[n] - 1 for n in c}
                w = max(ob, key=ob.get)
                over_best = f"{100 * ob[w]:+.1f} % (transition {w})"
            print(
                f"| {rig} | {kind} | {wall:.1f} | {cpu:.1f} | {rs[0]['ok']}/12 | {ratio} | "
                f"{within} | {excess} | {over_best} |"
            )
    print("\nEnergies [rad^2/s^3], library / full search:")
    for rig in files:
        lib, full = runs[rig, "library"][0], runs[rig, "full"][0]
        paths = lib.get("paths", {})
        cells = [
            f"{n}: {lib['costs'][n]:.1f}/{full['costs'][n]:.1f} ({paths.get(n, '?')})"
            for n in sorted(lib["costs"], key=int)
        ]
        print(f"  {rig}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
