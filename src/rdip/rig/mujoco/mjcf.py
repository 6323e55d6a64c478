"""The rig as an MJCF model, generated from `Params` alone (docs/reference/model.md).

Bodies and frames (world: z up, MuJoCo's gravity -g z):

    arm    hinge `theta` about world +z at the origin; its frame is the arm frame of docs/reference/model.md
           (x radial along the arm, y the direction of positive theta motion, z up).
    pend1  at (R1, 0, 0) in the arm frame, hinge `alpha` about -x: positive alpha tilts the
           pendulum toward +y. Body frame = the pendulum-1 axes of docs/reference/model.md (x radial, z along the
           link from the pivot, y completing), coinciding with the arm frame at alpha = 0.
           CoM at (r1 - R1, 0, l1), mass M1, inertia about the CoM in these axes
           [[Ixx1, 0, Ixz1], [0, Iyy1, 0], [Ixz1, 0, Izz1]] (MJCF `fullinertia`).
    pend2  at (0, 0, L1) in pend1, hinge `beta` about -x (relative angle), CoM at (r2, 0, l2),
           mass M2, inertia as for pendulum 1 with the index 2.

Joint damping c1 (alpha) and c2 (beta); Coulomb friction fc1, fc2 as MuJoCo's `frictionloss` on
the same joints (a soft constraint its solver resolves at every integrator stage, not the model's
tanh law: docs/reference/mujoco.md#coulomb-friction); no contacts. With friction loss two settings differ
from MuJoCo's defaults: `solreffriction` at the shortest time constant MuJoCo accepts, 2 x the
time step (the default 0.02 s let the friction reverse ~10 ms before the joint does), and the
solver tolerance 1e-15 (at the default 1e-8 the solver stopped before applying a friction of
1e-5 N m at all, and one of 1e-4 N m in part).

With friction loss the arm gets the armature ARM_ARMATURE. The drive computes the arm torque
before MuJoCo solves its constraints, so a friction force on a pendulum joint would also
accelerate the arm through the coupled mass matrix (1e-3 rad/s^2 at the rig profile's friction);
a kinematically driven arm is an infinitely heavy one, and the armature makes it one to 2e-9
rad/s^2 (it does not enter the pendulum equations, see below). Without friction loss there is no
armature (the model of before, to the bit).

Actuators:
    arm_lag    no force (gain 0); its activation is the actuator's lagged acceleration
               u_actual, a first-order filter of its ctrl (the command) with time constant
               `lag` [s], integrated by MuJoCo together with the mechanical state. Present
               only when lag > 0.
    arm_motor  a torque motor (gear 1, unlimited) on `theta`; the plant sets its ctrl at every
               integrator stage to the torque that makes theta_ddot equal u_actual exactly
               (rdip.rig.mujoco.drive).

The arm's own mass and inertia are not in Params and do not enter the pendulum equations when
the arm is driven kinematically (a prescribed theta_ddot makes them a pure torque offset). The
arm body gets `ARM_MASS` and a thin-rod inertia only so that MuJoCo has a well-posed mass matrix;
tests prove the pendulum accelerations do not depend on them.
"""

from __future__ import annotations

from rdip.core.params import Params

ARM_MASS = 0.1  # kg; irrelevant for the kinematically driven arm (see module docstring)
ARM_ARMATURE = 1e4  # kg m^2 on theta with friction loss (module docstring)
INTEGRATORS = ("RK4", "Euler", "implicitfast", "implicit")


def _f(v: float) -> str:
    return repr(float(v))


def _vec(*vals: float) -> str:
    return " ".join(_f(v) for v in vals)


def rig_mjcf(
    params: Params,
    timestep: float = 2.5e-4,
    integrator: str = "RK4",
    lag: float = 0.0,
    arm_mass: float = ARM_MASS,
) -> str:
    """MJCF text of the rig. `timestep` [s] of MuJoCo's integrator, `integrator` one of
    INTEGRATORS, `lag` [s] the actuator time constant (0: no lag actuator)."""
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator: expected one of {INTEGRATORS}, got {integrator!r}")
    if not timestep > 0:
        raise ValueError(f"timestep must be > 0 s, got {timestep}")
    p = params
    R1 = p.R1
    arm_len = max(R1, abs(p.r1), abs(R1 + p.r2))
    # Thin rod of length R1 about its end, as a nominal arm (does not enter the pendulum dynamics).
    i_rod = arm_mass * arm_len**2 / 3.0
    i_ax = max(1e-3 * i_rod, 1e-9)
    rad = 0.01  # visual radius of the link capsules [m]; geoms carry no mass (explicit inertials)
    lag_actuator = (
        f'    <general name="arm_lag" joint="theta" dyntype="filter" dynprm="{_f(lag)}" '
        'gaintype="fixed" gainprm="0" biastype="none" ctrllimited="false"/>\n'
        if lag > 0
        else ""
    )
    friction = p.fc1 > 0 or p.fc2 > 0
    armature = f' armature="{_f(ARM_ARMATURE)}"' if friction else ""
    solver = ' tolerance="1e-15"' if friction else ""
    stiff = f' solreffriction="{_f(2 * timestep)} 1"'
    loss1 = f' frictionloss="{_f(p.fc1)}"{stiff}' if p.fc1 > 0 else ""
    loss2 = f' frictionloss="{_f(p.fc2)}"{stiff}' if p.fc2 > 0 else ""
    hub = (
        f'          <geom name="pend2_hub" type="capsule" fromto="0 0 0 {_vec(p.r2, 0, 0)}" '
        f'size="{_f(rad)}" rgba=".6 .6 .6 1"/>\n'
        if abs(p.r2) > 1e-4
        else ""
    )
    return f"""<mujoco model="rdip">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(timestep)}" integrator="{integrator}" gravity="0 0 {_f(-p.g)}"{solver}>
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
    <joint armature="0" frictionloss="0" limited="false"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".85 .85 .85" rgb2=".75 .75 .75"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1=".6 .7 .85" rgb2=".15 .15 .2"
             width="64" height="64"/>
  </asset>
  <worldbody>
    <light pos="0.3 -0.6 1.2" dir="-0.25 0.5 -1" diffuse=".9 .9 .9"/>
    <geom name="floor" type="plane" size="1 1 0.01" pos="0 0 {_f(-(p.L1 + 2 * p.l2 + 0.05))}"
          material="grid"/>
    <geom name="tower" type="cylinder" fromto="0 0 {_f(-(p.L1 + 2 * p.l2 + 0.05))} 0 0 -0.02"
          size="0.02" rgba=".3 .3 .3 1"/>
    <camera name="side" pos="0.55 -0.75 0.25" xyaxes="0.8 0.6 0 -0.15 0.2 0.97"/>
    <body name="arm">
      <joint name="theta" type="hinge" axis="0 0 1" pos="0 0 0" damping="0"{armature}/>
      <inertial pos="{_vec(arm_len / 2, 0, 0)}" mass="{_f(arm_mass)}"
                fullinertia="{_vec(i_ax, i_rod, i_rod, 0, 0, 0)}"/>
      <geom name="arm" type="capsule" fromto="0 0 0 {_vec(R1, 0, 0)}" size="{_f(rad)}"
            rgba=".2 .4 .8 1"/>
      <body name="pend1" pos="{_vec(R1, 0, 0)}">
        <joint name="alpha" type="hinge" axis="-1 0 0" pos="0 0 0" damping="{_f(p.c1)}"{loss1}/>
        <inertial pos="{_vec(p.r1 - R1, 0, p.l1)}" mass="{_f(p.M1)}"
                  fullinertia="{_vec(p.Ixx1, p.Iyy1, p.Izz1, 0, p.Ixz1, 0)}"/>
        <geom name="pend1" type="capsule" fromto="0 0 0 {_vec(0, 0, p.L1)}" size="{_f(rad)}"
              rgba=".85 .3 .2 1"/>
        <body name="pend2" pos="{_vec(0, 0, p.L1)}">
          <joint name="beta" type="hinge" axis="-1 0 0" pos="0 0 0" damping="{_f(p.c2)}"{loss2}/>
          <inertial pos="{_vec(p.r2, 0, p.l2)}" mass="{_f(p.M2)}"
                    fullinertia="{_vec(p.Ixx2, p.Iyy2, p.Izz2, 0, p.Ixz2, 0)}"/>
{hub}          <geom name="pend2" type="capsule" fromto="{_vec(p.r2, 0, 0)} {_vec(p.r2, 0, 2 * p.l2)}"
                size="{_f(rad)}" rgba=".95 .7 .1 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
{lag_actuator}    <motor name="arm_motor" joint="theta" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def compile_model(params: Params, **kwargs):
    """The compiled `mujoco.MjModel` of `rig_mjcf(params, **kwargs)`."""
    import mujoco

    return mujoco.MjModel.from_xml_string(rig_mjcf(params, **kwargs))
