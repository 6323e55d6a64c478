"""The benchmarks' second rig: every parameter of the paper's rig 10 % off.

Each field except g is multiplied by 1.1 or 0.9, the sign drawn from numpy's
`default_rng(0)` (the first seed whose draw is a rigid body): nothing prepared for the paper's
rig (mesh sizes, guesses, cached solves) fits it. Built at run time from `Params()`, so that new
fields of `Params` keep their defaults.

    python benchmarks/off_rig.py FILE     # write it as a parameter file (`rdip solve --params`)
"""

from __future__ import annotations

import sys

import numpy as np

from rdip.core.params import Params

SEED = 0
OFF = 0.10
# The fields drawn (g is no property of the rig); fields added to Params later keep defaults.
FIELDS = "M1 M2 Ixx1 Iyy1 Izz1 Ixz1 Ixx2 Iyy2 Izz2 Ixz2 l1 l2 L1 R1 r1 r2 c1 c2".split()


def off_rig() -> Params:
    """The paper's rig with every field in FIELDS scaled by 1 +- OFF (seeded signs)."""
    base = Params()
    signs = np.random.default_rng(SEED).choice([-1.0, 1.0], len(FIELDS))
    return base.replace(
        **{n: getattr(base, n) * (1 + OFF * s) for n, s in zip(FIELDS, signs, strict=True)}
    )


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python benchmarks/off_rig.py FILE")
    off_rig().to_toml(sys.argv[1], {"made_by": "benchmarks/off_rig.py", "seed": SEED})
    print(f"wrote {sys.argv[1]} (parameters {off_rig().content_hash()})")
