"""A second opinion: the tour flown on the rig rebuilt in MuJoCo from its geometry alone
(an independent physics engine), beside the same tour on the package's own model.

    python examples/04_mujoco.py [--out DIR]        (needs: pip install 'rdip[mujoco]')
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

import rdip

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
args = ap.parse_args()

plan = rdip.plan()
runs = {plant: rdip.fly(plan, plant=plant, seed=1) for plant in ("builtin", "mujoco")}
for plant, run in runs.items():
    print(f"{plant:8s}: {run.n_succeeded}/{len(run.metrics)} transitions succeeded")
gap = np.abs(runs["mujoco"].log.x_true[:, :3] - runs["builtin"].log.x_true[:, :3]).max()
print(f"largest angle difference between the two plants over the tour: {gap:.2e} rad")
runs["mujoco"].write(args.out / "run_mujoco")
print(f"wrote {args.out / 'run_mujoco'}")
