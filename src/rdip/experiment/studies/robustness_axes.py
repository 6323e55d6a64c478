"""The axes of the robustness benchmark (`rdip robustness`, docs/reference/robustness.md) and what one of
their levels does to the simulated rig.

Each axis changes one thing of the plant and leaves everything else nominal: the `rig` profile
of rdip.rig.plant (quantised encoders, the one-sample delay the controller compensates, 3 ms
actuator lag, saturation, its small Coulomb friction) without its random parameter mismatch and
encoder zero offsets (`base_profile`), flown by a controller designed once for the nominal
model. Levels are in the axis's display unit (`Axis.unit`); `apply` turns
one into the plant's parameters and profile.

    parameters  each physical parameter alone scaled by 1 + e, e = -25 .. +25 % (21 levels)
    delay       command delay the controller does not know, 0 .. 20 ms (1 ms steps)
    noise       Gaussian encoder noise (std, on top of quantisation), 0 .. 10 counts of the
                finest encoder (theta's), several seeds per level
    lag         actuator lag (first order), 0 .. 20 ms; the rig's is 3 ms
    gain        actuator gain (the drive delivers gain x command), 0.8 .. 1.2
    friction    Coulomb friction in both pendulum joints beyond the rig's, 0 .. 1 % of each
                pendulum's gravity torque held horizontal
    pushes      two joint-rate kicks per flight (mid-transition, then early in the hold after),
                each on a seeded pendulum with a seeded sign, 0 .. 2 rad/s, several seeds per
                level
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rdip.core.errors import ParamsError, RdipError
from rdip.core.hardware import ENCODER_RESOLUTION
from rdip.core.param_ranges import gravity_torque
from rdip.core.params import Params
from rdip.rig.plant import PlantProfile, get_profile


def _levels(lo: float, hi: float, n: int) -> tuple[float, ...]:
    # rounded: linspace's last bits would show in the files as 0.30000000000000004
    return tuple(round(float(v), 9) for v in np.linspace(lo, hi, n))


# Parameters: +-25 % in 21 steps, as the double-pendulum leaderboard's robustness benchmark.
# Not swept: g (a constant of the site) and Coulomb friction fields (the friction axis).
PARAMETER_LEVELS = _levels(-25.0, 25.0, 21)  # %
NOT_SWEPT = ("g", "fc1", "fc2")
SWEPT_PARAMETERS = tuple(n for n in Params.names() if n not in NOT_SWEPT)
# Noise: 10 counts of the theta encoder (3.1 mrad) is 4 alpha and 2 beta counts; the
# supervisor's fixed encoder gate (20 counts on two samples running, 6.3 mrad on theta) would
# then be 2 standard deviations away: its gates widen with the noise they see
# (rdip.feedback.supervisor, docs/reference/reliability.md "False alarms").
NOISE_COUNTS = tuple(float(c) for c in range(11))
# Friction: added to the rig's own (rdip.rig.plant.RIG_COULOMB, 0.01 and 0.005 mN m), a fraction
# of each pendulum's gravity torque M g l held horizontal (rdip.core.param_ranges
# .gravity_torque: 0.13 and 0.17 N m for the paper's rig). 1 % (1.3 and 1.7 mN m) is 55 and 160
# times the viscous torques c1, c2 at 10 rad/s, and the drag of a contact-sealed miniature ball
# bearing (~1 mN m; an open one under the pendulums' 2-3 N is mu P d / 2 ~ 0.02 mN m).
FRICTION_PERCENT = _levels(0.0, 1.0, 11)
# Pushes: a kick of dv on an upright pendulum moves it by about dv / lambda before the loop
# turns it back, lambda = 5.8 .. 13.5 /s the unstable eigenvalues of the upright equilibria
# (EP1 8.4, EP2 9.3, EP3 5.8 and 13.5 /s); 2 rad/s is then 0.15 - 0.34 rad, several times the
# 0.05 rad success band and a third of the supervisor's 1 rad neighbourhood.
PUSH_LEVELS = _levels(0.0, 2.0, 9)  # rad/s
# The hold push comes early in the hold, uniformly in [0.1, 0.3] s after the transition's end:
# the loop then has the most time to settle before it is judged (at least cycle - T - 1.3 s,
# 0.7 s for the paper's longest transition; an upright hold needs ~1 s after a 0.5 rad/s kick).
PUSH_HOLD_START = 0.1  # s after the transition's end
PUSH_HOLD_SPREAD = 0.2  # s


@dataclass(frozen=True)
class Axis:
    """One axis: `levels` in `unit`, `nominal` the level of the unperturbed rig; `random`:
    a level is flown with several seeds (`trials`); `field`: the PlantProfile field it sets
    ('' for parameters, which change the plant's Params); `why`: how its levels were chosen."""

    name: str
    label: str
    unit: str
    levels: tuple[float, ...]
    nominal: float
    random: bool
    field: str
    why: str


AXES: tuple[Axis, ...] = (
    Axis(
        "parameters",
        "each physical parameter alone",
        "%",
        PARAMETER_LEVELS,
        0.0,
        False,
        "",
        "the leaderboard's +-25 % in 21 steps; levels that make no rigid body are not flown",
    ),
    Axis(
        "delay",
        "unknown command delay",
        "ms",
        _levels(0.0, 20.0, 21),
        0.0,
        False,
        "extra_delay_steps",
        "1 ms (one sample) steps up to 20 ms, beyond the rig's compensated 1 ms",
    ),
    Axis(
        "noise",
        "encoder noise std",
        "counts",
        NOISE_COUNTS,
        0.0,
        True,
        "noise_std",
        "counts of the finest encoder (theta, 2 pi / 20000 rad); 10 counts = 2 sigma of the "
        "supervisor's fixed 20-count gate, which widens with the noise it sees",
    ),
    Axis(
        "lag",
        "actuator lag",
        "ms",
        _levels(0.0, 20.0, 21),
        3.0,
        False,
        "lag",
        "the drive's first-order time constant, 0 to 20 ms around the rig's 3 ms",
    ),
    Axis(
        "gain",
        "actuator gain",
        "x",
        _levels(0.8, 1.2, 21),
        1.0,
        False,
        "actuator_gain",
        "the drive delivers gain x command, +-20 %",
    ),
    Axis(
        "friction",
        "Coulomb friction, pendulum joints",
        "% of gravity torque",
        FRICTION_PERCENT,
        0.0,
        False,
        "coulomb",
        "up to 1 % of each pendulum's gravity torque M g l (1.3, 1.7 mN m), 55-160 x the "
        "viscous torque at 10 rad/s",
    ),
    Axis(
        "pushes",
        "pushes on the pendulums",
        "rad/s",
        PUSH_LEVELS,
        0.0,
        True,
        "pushes",
        "a joint-rate kick mid-transition and one in the hold after, up to 2 rad/s "
        "(0.15-0.34 rad of swing at the upright equilibria's unstable rates)",
    ),
)
AXIS_NAMES = tuple(a.name for a in AXES)


def get_axis(name: str) -> Axis:
    for a in AXES:
        if a.name == name:
            return a
    raise RdipError(f"unknown robustness axis {name!r} (expected one of {', '.join(AXIS_NAMES)})")


def quick_axis(axis: Axis) -> Axis:
    """The axis at three levels (its lowest, its nominal, its highest): the tests' --quick."""
    keep = sorted({axis.levels[0], axis.nominal, axis.levels[-1]})
    return replace(axis, levels=tuple(keep))


def base_profile() -> PlantProfile:
    """The benchmark's nominal plant: the rig profile without its random imperfections (the
    parameter mismatch and the encoder zero offsets, drawn per flight), so that each axis is
    alone and a deterministic axis's levels differ in that axis only."""
    return replace(get_profile("rig"), mismatch=0.0, encoder_offset=0.0)


def scaled(params: Params, name: str, percent: float) -> Params | None:
    """`params` with field `name` scaled by 1 + percent / 100, or None when that is no rigid
    body (rdip.core.params' checks: pendulum 1 is nearly planar, Iyy1 = Ixx1 + Izz1 within
    0.06 %, so its principal moments cannot change alone)."""
    try:
        return params.replace(**{name: getattr(params, name) * (1 + percent / 100)})
    except ParamsError:
        return None


@dataclass(frozen=True)
class FlightTiming:
    """Where a transition lies in its flight [s]: its start, its duration, the end of its
    cycle (the last second before it is judged)."""

    start: float
    duration: float
    end_of_cycle: float


def push_times(timing: FlightTiming, rng: np.random.Generator) -> tuple[float, float]:
    """(t_transition, t_hold) [s]: uniform over the middle half of the transition, and
    uniform over [PUSH_HOLD_START, PUSH_HOLD_START + PUSH_HOLD_SPREAD] s after its end (but
    before the judged last second)."""
    a, T = timing.start, timing.duration
    t1 = a + T * rng.uniform(0.25, 0.75)
    t2 = a + T + PUSH_HOLD_START + PUSH_HOLD_SPREAD * rng.uniform()
    return float(t1), float(min(t2, timing.end_of_cycle - 1.0))


def apply(
    axis: Axis,
    level: float,
    params: Params,
    profile: PlantProfile,
    rng: np.random.Generator,
    timing: FlightTiming,
    parameter: str = "",
) -> tuple[Params, PlantProfile]:
    """(the plant's Params, its profile) at `level` of `axis`. `parameter`: the
    field the parameters axis scales (ParamsError if that is no rigid body); `rng`: the job's
    generator (the pushes' joints, signs and times); `timing`: the flight's transition."""
    if axis.name == "parameters":
        p = scaled(params, parameter, level)
        if p is None:
            raise ParamsError(f"{parameter} x {1 + level / 100:g} is no rigid body")
        return p, profile
    if axis.name == "delay":
        return params, replace(profile, extra_delay_steps=int(round(level)))
    if axis.name == "noise":
        return params, replace(profile, noise_std=level * float(ENCODER_RESOLUTION[0]))
    if axis.name == "lag":
        return params, replace(profile, lag=level / 1000.0)
    if axis.name == "gain":
        return params, replace(profile, actuator_gain=level)
    if axis.name == "friction":
        add = (level / 100 * gravity_torque(params, k) for k in ("1", "2"))
        fc = tuple(c + a for c, a in zip(profile.coulomb, add, strict=True))
        return params, replace(profile, coulomb=fc)
    if axis.name == "pushes":
        from rdip.rig.plant import Push

        times = push_times(timing, rng)
        joints = rng.integers(1, 3, size=2)
        signs = rng.choice((-1.0, 1.0), size=2)
        pushes = tuple(
            Push(t, int(j), float(s * level)) for t, j, s in zip(times, joints, signs, strict=True)
        )
        return params, replace(profile, pushes=pushes if level > 0 else ())
    raise RdipError(f"unknown robustness axis {axis.name!r}")
