"""Solve one transition by direct collocation: the swing-up EP0 -> EP3 (transition 11, the
paper's Figure 8), verified independently, written as a trajectory file with its sidecar.

    python examples/02_one_transition.py [--transition 11] [--out DIR]
"""

import argparse
import tempfile
from pathlib import Path

import rdip
from rdip.feedforward.pipeline import SolverSettings

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--transition", type=int, default=11)
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
args = ap.parse_args()

# One Hermite-Simpson start from the straight line: quick (rdip solve searches 5 more).
quick = SolverSettings(explore=("hermite-simpson",), starts=0)
sols = rdip.solve([args.transition], settings=quick, cache=None)
sol = sols[args.transition]
v = sol.meta["verification"]
print(sols.table())
print(
    f"energy {sol.energy:.2f} rad^2/s^3 on N = {sol.meta['n_segments']}; the independent "
    f"check passed: {v['passed']} (largest angle error over a knot interval "
    f"{v['dynamics_error_angles_rad']:.1e} rad)"
)
sols.write(args.out / "solve")
print(f"wrote {args.out / 'solve'} (transition_{args.transition:02d}.csv + .json, figures 8, 9)")
