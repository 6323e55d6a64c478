"""The paper's experiment: the 12 transitions in one 65 s tour at 1 kHz on the simulated rig,
with the default design, recorded in a run folder with its report.

    python examples/03_tour.py [--design NAME] [--out DIR]

The first run solves the 12 transitions (a few minutes on 2 cores); later runs take them from
the solve cache (~/.cache/rdip/trajectories, or $RDIP_CACHE).
"""

import argparse
import tempfile
from pathlib import Path

import rdip

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--design", default=None, help="a design name or file (default: adaptive)")
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
args = ap.parse_args()

plan = rdip.plan(design=args.design, progress=print)  # trajectories, gains, 1 kHz schedule
run = rdip.fly(plan, profile="rig", seed=1)
print(run.summary())
run.write(args.out / "run")
print(f"{run.n_succeeded}/{len(run.metrics)} transitions; wrote {args.out / 'run'}/report.html")
