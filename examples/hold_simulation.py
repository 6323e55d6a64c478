"""LQ hold at the upright equilibrium EP3: design the 1 kHz gain and fly 6 s on the simulated
rig from a 0.1 rad push on pendulum 1.

    python examples/hold_simulation.py [--out DIR]

The controller sees the true state (no estimator) to keep the example short; `rdip run` uses
the full controller of rdip.feedback.controller (Kalman filter, delay compensation, safety checks).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rdip.core.equilibria import equilibrium_by_name, wrap_angle
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.params import Params
from rdip.feedback.hold import hold_gains
from rdip.rig.plant import get_profile
from rdip.rig.simulated import SimulatedRig
from rdip.viz.feedforward import save_figure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: a temp dir)")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="rdip_example_"))

    params = Params()
    ep = equilibrium_by_name("EP3")
    hold = hold_gains(ep, params)  # K_d: (1, 7), u = -K_d (x - x_ep)
    print(f"{ep.name} ({ep.label}) hold gain K_d = {np.array2string(hold.K_d[0], precision=2)}")
    print(f"slowest discrete closed-loop pole |z| = {np.abs(hold.poles_d).max():.5f}")

    x0 = ep.state.copy()
    x0[1] += 0.1  # push pendulum 1 by 0.1 rad
    rig = SimulatedRig(params, get_profile("ideal"), x0, np.random.default_rng(0))
    n = int(round(6.0 / SAMPLE_PERIOD))
    t = np.arange(n) * SAMPLE_PERIOD
    x = np.empty((n, 7))
    u = np.empty(n)
    for k in range(n):  # step by integer index: t = k dt
        x[k] = rig.state
        dx = x[k] - ep.state
        dx[1:3] = wrap_angle(dx[1:3])
        u[k] = -float(hold.K_d[0] @ dx)
        rig.step(u[k])
    print(
        f"after 6 s: |alpha| = {abs(x[-1, 1]):.1e} rad, |beta| = {abs(x[-1, 2]):.1e} rad, "
        f"|theta| = {abs(x[-1, 0]):.1e} rad; peak |u| = {np.abs(u).max():.1f} rad/s^2"
    )

    fig = Figure(figsize=(8, 5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for i, name in enumerate(("theta", "alpha", "beta")):
        axes[0].plot(t, x[:, i], label=name)
    axes[0].set_ylabel("angle [rad]")
    axes[0].legend()
    axes[1].plot(t, u, color="tab:green")
    axes[1].set_ylabel("u [rad/s^2]")
    axes[1].set_xlabel("t [s]")
    save_figure(fig, out / "hold_EP3.png")
    print(f"wrote {out}/hold_EP3.png")


if __name__ == "__main__":
    main()
