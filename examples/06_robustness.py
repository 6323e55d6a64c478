"""The per-axis robustness benchmark, quick: each transition flown alone against one plant
imperfection at a time (an unknown command delay, the drive's lag), three levels per axis.

    python examples/06_robustness.py [--out DIR]
"""

import argparse
import tempfile
from pathlib import Path

import rdip
from rdip.experiment.studies.robustness_score import robustness_table

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
args = ap.parse_args()

plan = rdip.plan()
bench = rdip.robustness(plan, axes=("delay", "lag"), quick=True, seed=0)
print(robustness_table(bench), end="")
for a in bench.axes:
    print(
        f"{a.axis.name}: score {a.sweep.score:.3f}, tolerance {a.sweep.tolerance:g} {a.axis.unit}"
    )
