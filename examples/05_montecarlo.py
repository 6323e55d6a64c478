"""Robustness of whole tours: seeded tours with every physical parameter of the simulated rig
drawn uniformly within +-5 % and +-10 % of nominal, the controller designed for the nominal rig.

    python examples/05_montecarlo.py [--trials 20] [--out DIR]
"""

import argparse
import tempfile
from pathlib import Path

import rdip
from rdip.experiment.studies.montecarlo import montecarlo_table

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--trials", type=int, default=20)
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
args = ap.parse_args()

plan = rdip.plan()
study = rdip.montecarlo(plan, levels=(5.0, 10.0), trials=args.trials, seed=0)
print(f"success rate [%] per transition, {args.trials} tours per level")
print(montecarlo_table(study))
print(study.verdict())
for level, rate in zip(study.levels, study.tour_rates, strict=True):
    print(f"whole tours at +-{level:g} %: {100 * rate:.0f} % succeeded")
