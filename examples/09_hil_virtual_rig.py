"""Hardware in the loop without hardware: a virtual rig (the simulated plant behind the wire
protocol, in lockstep) serves a pseudo-terminal, and the host flies the tour over it, clocked by
the rig's samples, exactly as `rdip hil --port /dev/ttyACM0` flies a real rig.

    python examples/09_hil_virtual_rig.py [--out DIR]

With a real rig: `rdip hil --port DEVICE --out DIR`; a virtual rig in its own process:
`rdip virtual-rig --port pty` (docs/reference/protocol.md).
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

import rdip
from rdip.experiment.tour.hil import run_hil, write_hil
from rdip.link.virtual_rig import start_virtual_rig
from rdip.rig.plant import get_profile

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
out = ap.parse_args().out

plan = rdip.plan()  # the default design, for a rig with quantised encoders
profile = get_profile("rig")
thread, address, rig = start_virtual_rig(
    "pty", params=plan.params, catalogue=plan.catalogue, profile=profile, seed=1, lockstep=True
)
hil = run_hil(address, plan)  # handshake, then one COMMAND per SAMPLE the rig sends
thread.join(30.0)
write_hil(out / "hil", hil)
sim = rdip.fly(plan, profile=profile, seed=1)  # the same rig and seed, in simulation
same = np.array_equal(hil.result.log.u, sim.log.u)
print(f"over {address}: {hil.result.n_succeeded}/{len(plan.catalogue)} transitions, "
      f"{hil.flight.stats.samples} samples; the commands equal the simulation's: {same}")  # fmt: skip
print(f"wrote {out / 'hil'} (the run folder plus link_timing.json)")
