"""Which physics integrates the simulated rig: the package's own model or MuJoCo.

`make_plant(kind, params, profile, x0, rng)` returns an object with the interface of
`rdip.rig.simulated.SimulatedRig` (`state`, `u_actual`, `measure()`, `step(u_cmd)`):

    builtin  rdip.rig.simulated.SimulatedRig: RK4 on the package's equations of motion
    mujoco   rdip.rig.mujoco.MujocoRig: MuJoCo's RK4 on an MJCF model built from the geometry
             (needs the optional dependency `mujoco`)
"""

from __future__ import annotations

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.rig.plant import PlantProfile
from rdip.rig.simulated import SimulatedRig

PLANT_KINDS = ("builtin", "mujoco")


def make_plant(
    kind: str, params: Params, profile: PlantProfile, x0: np.ndarray, rng: np.random.Generator
):
    """The plant of the given kind (see the module docstring)."""
    if kind == "builtin":
        return SimulatedRig(params, profile, x0, rng)
    if kind == "mujoco":
        try:
            from rdip.rig.mujoco.plant import MujocoRig
        except ImportError as e:  # mujoco itself missing
            raise RdipError(
                f"the MuJoCo plant needs the Python package 'mujoco' ({e}); "
                "install it with: pip install 'mujoco>=4.0'"
            ) from None
        return MujocoRig(params, profile, x0, rng)
    raise RdipError(f"unknown plant {kind!r} (expected one of {', '.join(PLANT_KINDS)})")
