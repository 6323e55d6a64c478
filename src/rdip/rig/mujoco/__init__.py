"""The rig in MuJoCo: an independent physics engine as the plant (docs/reference/mujoco.md).

Modules, one job each:
    mjcf     the MJCF model generated from `Params` (geometry, masses, full inertia tensors)
    drive    the kinematic arm drive (exact arm torque for a prescribed theta_ddot)
    plant    `MujocoRig`, the plant with the interface of `rdip.rig.simulated.SimulatedRig`
    compare  the tour on both plants and how far their trajectories drift apart
    render   offscreen frames of a run (needs an OpenGL backend: OSMesa or EGL)

Importing this package does not import MuJoCo; `make_plant` (rdip.rig.kinds) does so on demand.
"""

from rdip.rig.kinds import PLANT_KINDS, make_plant

__all__ = ["PLANT_KINDS", "make_plant"]
