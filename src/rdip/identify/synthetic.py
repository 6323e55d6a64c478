"""Synthetic recordings from a simulated rig: the package's own (rdip.rig.simulated) or MuJoCo.

The rig integrates the full double-pendulum model (RK4, 4 substeps per 1 ms sample) under the
commands held per sample and reads the three encoders (quantised to 2 pi / CPR, optionally with
Gaussian noise). A single-pendulum recording uses `pendulum2_removed`: pendulum 2's mass,
inertias and (viscous and Coulomb) friction scaled by 1e-9 (Params requires positive masses; a
1e-10 kg pendulum is outside the plausible ranges, so it is built with `Params.without_ranges`).
Its natural frequency, damping ratio and Coulomb deceleration are scale-free, so it still moves
normally, but its reaction on pendulum 1 is 1e-9 of the real one: the record is that of
pendulum 1 alone to far below encoder resolution.
"""

from __future__ import annotations

import numpy as np

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.params import Params
from rdip.identify.experiments import Excitation
from rdip.identify.recording import Recording
from rdip.identify.reduced import PENDULUM2_FIELDS
from rdip.rig.kinds import make_plant
from rdip.rig.plant import PlantProfile

REMOVED_SCALE = 1e-9


def pendulum2_removed(params: Params) -> Params:
    """`params` with pendulum 2 made (practically) massless, for a single-pendulum rig."""
    scaled = {n: getattr(params, n) * REMOVED_SCALE for n in PENDULUM2_FIELDS}
    return Params.without_ranges(**{**params.as_dict(), **scaled})  # no rig: 1e-10 kg


def synthesise(
    params: Params,
    exc: Excitation,
    alpha0: float,
    beta0: float = 0.0,
    rng: np.random.Generator | None = None,
    noise_std: float = 0.0,
    quantise: bool = True,
    single: bool = False,
    plant: str = "builtin",
) -> Recording:
    """Record `exc` on the simulated rig from rest at (0, alpha0, beta0). Sample k is read at
    t_k = k dt, before u_k is applied. `single`: pendulum 2 removed, no beta column. `plant`:
    a kind of `rdip.rig.kinds` ('mujoco' records on the independent MuJoCo rig)."""
    rig_params = pendulum2_removed(params) if single else params
    profile = PlantProfile("identification", quantise=quantise, noise_std=noise_std)
    rng = rng if rng is not None else np.random.default_rng(0)
    x0 = np.array([0.0, alpha0, beta0, 0.0, 0.0, 0.0, 0.0])
    rig = make_plant(plant, rig_params, profile, x0, rng)
    y = np.empty((exc.t.size, 3))
    for k in range(exc.t.size):
        y[k] = rig.measure()
        rig.step(float(exc.u[k]))
    return Recording(
        t=np.arange(exc.t.size) * SAMPLE_PERIOD,
        theta=y[:, 0],
        alpha=y[:, 1],
        beta=None if single else y[:, 2],
        source=f"{'MuJoCo' if plant == 'mujoco' else 'synthetic'} {exc.kind}",
    )
