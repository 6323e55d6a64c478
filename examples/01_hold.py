"""Hold the upright equilibrium EP3 against a push: the default design's LQ hold flown alone,
with the full controller (Kalman filter on the quantised encoders, supervisor), on the
simulated rig (profile `rig`: one-sample delay, 3 ms drive lag, +-3 % parameter mismatch).

    python examples/01_hold.py [--out DIR]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rdip

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
out = ap.parse_args().out

flight = rdip.hold("EP3", push=(0.0, 0.1, -0.05), seconds=4.0)
log = flight.log
print(f"EP3 hold gain K_d = {np.array2string(flight.gains.K_d[0], precision=1)}")
print(f"slowest closed-loop pole |z| = {np.abs(flight.gains.poles_d).max():.5f}")
err = np.abs(log.x_true[-1, :3] - log.x_ref[-1, :3])
print(
    f"after {log.t[-1]:.1f} s: |theta, alpha, beta - EP3| = {np.array2string(err, precision=4)} "
    f"rad, peak |u| = {np.abs(log.u).max():.1f} rad/s^2, settled: {flight.settled}"
)
fig = Figure(figsize=(8, 5), layout="constrained")
top, bottom = fig.subplots(2, 1, sharex=True)
for i, name in enumerate(("theta", "alpha", "beta")):
    top.plot(log.t, log.x_true[:, i] - log.x_ref[:, i], label=f"{name} - {name}*")
top.set_ylabel("error [rad]")
top.legend()
bottom.plot(log.t, log.u, color="tab:green")
bottom.set(xlabel="t [s]", ylabel="u [rad/s^2]")
out.mkdir(parents=True, exist_ok=True)
fig.savefig(out / "hold_EP3.png", dpi=100)
print(f"wrote {out / 'hold_EP3.png'}")
