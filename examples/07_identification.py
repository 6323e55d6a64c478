"""Identify your own rig's pendulum 1 from a free decay: a recording is made on a simulated rig
whose parameters are not the paper's (Ixx1 and c1 changed), then its inertia and viscous
friction are estimated back from the paper's values as the prior, with standard errors.

    python examples/07_identification.py [--out DIR]

On a real rig: record the free decay (`rdip excite free-decay --out decay.csv`), then
`rdip identify RECORDING.csv --pendulum 1 --mass ... --com ...` (docs/reference/identification.md).
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from rdip import Params
from rdip.identify import SINGLE, arm_input_from_recording, free_decay, identify, write_recording
from rdip.identify.synthetic import synthesise

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
out = ap.parse_args().out

truth = Params().replace(Ixx1=1.1e-3, c1=3.0e-6)  # "your" rig: not the paper's values
rec = synthesise(truth, free_decay(10.0), alpha0=-np.pi + 0.4, single=True)  # 10 s, 20k CPR
out.mkdir(parents=True, exist_ok=True)
write_recording(out / "free_decay.csv", rec)
est = identify(rec, SINGLE, Params(), ("Ixx1", "c1"), arm_input_from_recording(rec))
for name in ("Ixx1", "c1"):
    v, se, true = est.value(name), est.std_error(name), getattr(truth, name)
    print(f"{name}: {v:.6g} +- {se:.2g} (true {true:.6g}, error {100 * (v / true - 1):+.3f} %)")
print(f"wrote {out / 'free_decay.csv'}")
