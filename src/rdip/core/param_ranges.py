"""Plausible ranges of the rig parameters and the checks that enforce them (used by `Params`).

`RANGES` gives each kind of field (mass, length, inertia...) its accepted [lo, hi] as a
`FieldRange`; the checks add the rules tying fields together: a rigid-body inertia tensor, each
pendulum's radius of gyration sqrt(I/M) within [GYRATION_MIN, GYRATION_MAX], its viscous
friction at most DAMPING_RATIO_MAX times `critical_damping` and its Coulomb friction at most
COULOMB_RATIO_MAX times its `gravity_torque`. Each failure is a one-line ParamsError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rdip.core.errors import ParamsError

if TYPE_CHECKING:
    from rdip.core.params import Params


# Relative slack on the triangle inequality of principal moments: Table 1's pendulum 1 satisfies it
# with a margin of only 6e-4 relative, so only rounding-level violations may pass.
_TRIANGLE_SLACK = 1e-9

# Plausible ranges, tabletop to lab scale. MASS: 1 g (a 3-D printed link) to 50 kg (more than any
# arm motor of a lab rig swings at 1 kHz). LENGTH: 1 mm to 5 m (a desktop rig to one filling a lab).
MASS_MIN, MASS_MAX = 1e-3, 50.0  # kg
LENGTH_MIN, LENGTH_MAX = 1e-3, 5.0  # m
# Radius of gyration sqrt(I / M) of every principal moment of a pendulum about its CoM: from
# 0.1 mm (a 0.3 mm wire about its own axis) to 5 m (LENGTH_MAX); outside it the inertia does not
# belong to that mass (typically a unit slip: kg cm^2 or g mm^2 for kg m^2).
GYRATION_MIN, GYRATION_MAX = 1e-4, 5.0  # m
INERTIA_MIN, INERTIA_MAX = MASS_MIN * GYRATION_MIN**2, MASS_MAX * GYRATION_MAX**2  # kg m^2
# Gravity: the Moon (1.6) to Jupiter (24.8), and an inclined rig's reduced g in between.
GRAVITY_MIN, GRAVITY_MAX = 1.0, 30.0  # m/s^2
# Viscous friction of a joint at most this many times the critical damping of its pendulum
# swinging alone about its pivot, 2 sqrt((Ixx + M l^2) M g l): beyond it the pendulum creeps and
# can never be swung up (larger values are a unit slip).
DAMPING_RATIO_MAX = 100.0
# Coulomb friction of a joint at most COULOMB_RATIO_MAX times the gravity torque M g l of its
# pendulum held horizontal: with more, the pendulum stops anywhere within asin(0.1) = 5.7 deg of
# hanging (no rig for swing-ups; a larger value is a slip, mN m for N m), and the smooth law's
# slope nears RK4's stability limit at the simulated rig's 0.25 ms steps (reached at 37 % of the
# paper's rig's gravity torques, 19 % at identification's 0.5 ms: docs/reference/model.md#joint-friction).
COULOMB_RATIO_MAX = 0.1


@dataclass(frozen=True)
class FieldRange:
    """Where a field is accepted: [lo, hi] in its unit, the rule that narrows it given other
    fields (empty if none) and why those bounds."""

    lo: float
    hi: float
    rule: str
    why: str

    def contains(self, v: float) -> bool:
        return self.lo <= v <= self.hi

    def text(self, unit: str = "") -> str:
        """'[0.001, 50] kg', '[0, inf) N m s/rad'..."""
        hi = "inf)" if math.isinf(self.hi) else f"{self.hi:g}]"
        return f"[{self.lo:g}, {hi}" + (f" {unit}" if unit else "")


RANGES = {
    "mass": FieldRange(
        MASS_MIN, MASS_MAX, "", "1 g (a 3-D printed link) to 50 kg (more than a lab arm swings)"
    ),
    "length": FieldRange(
        LENGTH_MIN, LENGTH_MAX, "", "1 mm to 5 m: a desktop rig to a lab-sized one"
    ),
    "offset": FieldRange(
        -LENGTH_MAX, LENGTH_MAX, "", "the 5 m length scale, either side of the pivot plane"
    ),
    "inertia": FieldRange(
        INERTIA_MIN,
        INERTIA_MAX,
        f"[M ({1e3 * GYRATION_MIN:g} mm)^2, M ({GYRATION_MAX:g} m)^2] kg m^2",
        "1 g x (0.1 mm)^2 to 50 kg x (5 m)^2; the radius of gyration sqrt(I/M) of every "
        "principal moment within 0.1 mm (a thin wire) and 5 m, so the inertia fits the mass",
    ),
    "product": FieldRange(
        -INERTIA_MAX,
        INERTIA_MAX,
        "a positive-definite tensor: |Ixz| < sqrt(Ixx Izz)",
        "the principal-inertia bound; the tensor must be one a rigid body can have",
    ),
    "damping": FieldRange(
        0.0,
        math.inf,
        f"[0, {DAMPING_RATIO_MAX:g} x critical] N m s/rad",
        f"no negative friction; at most {DAMPING_RATIO_MAX:g} x the critical damping "
        "2 sqrt((Ixx + M l^2) M g l) of the pendulum alone, beyond which it cannot be swung up",
    ),
    "coulomb": FieldRange(
        0.0,
        math.inf,
        f"[0, {COULOMB_RATIO_MAX:g} M g l] N m",
        f"no negative friction; at most {COULOMB_RATIO_MAX:g} x the gravity torque M g l of the "
        "pendulum alone held horizontal, beyond which it stops anywhere within 5.7 deg of hanging",
    ),
    "gravity": FieldRange(
        GRAVITY_MIN, GRAVITY_MAX, "", "the Moon (1.6) to Jupiter (24.8), and an inclined rig"
    ),
}


def critical_damping(params: Params, k: str) -> float:
    """Critical viscous friction [N m s/rad] of pendulum k ('1' or '2') swinging alone about its
    pivot (the arm axis, body x): 2 sqrt(J M g l) with J = Ixx + M l^2."""
    m, l, ixx = (float(getattr(params, n + k)) for n in ("M", "l", "Ixx"))
    return 2.0 * math.sqrt((ixx + m * l * l) * m * float(params.g) * l)


def gravity_torque(params: Params, k: str) -> float:
    """Gravity torque [N m] of pendulum k ('1' or '2') alone, held horizontal: M g l."""
    m, l = (float(getattr(params, n + k)) for n in ("M", "l"))
    return m * float(params.g) * l


def _show(v: Any, n: int = 40) -> str:
    """repr(v) for a one-line message, clipped to n characters."""
    text = repr(v)
    return text if len(text) <= n else text[: n - 3] + "..."


def _check_value(name: str, value: Any, meta: dict, ranges: bool) -> None:
    unit, kind = meta["unit"], meta["kind"]
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParamsError(f"field '{name}' must be a number in {unit}, got {_show(value)}")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise ParamsError(f"field '{name}' must be finite, got {v}")
    if kind in ("mass", "length", "inertia", "gravity") and v <= 0:
        what = {
            "mass": "mass",
            "length": "length",
            "inertia": "principal inertia",
            "gravity": "gravitational acceleration",
        }[kind]
        raise ParamsError(
            f"field '{name}' is a {what} and must be > 0 {unit}, got {v:g}"
            + (f" (accepted range {meta['range'].text(unit)})" if ranges else "")
        )
    if kind == "damping" and v < 0:
        raise ParamsError(
            f"field '{name}' is a friction coefficient and must be >= 0 {unit}, got {v:g}"
        )
    if kind == "coulomb" and v < 0:
        raise ParamsError(f"field '{name}' is a friction torque and must be >= 0 {unit}, got {v:g}")
    r: FieldRange = meta["range"]
    if ranges and not r.contains(v):
        raise ParamsError(
            f"field '{name}' = {v:g} {unit} is outside the accepted range {r.text(unit)} "
            f"({meta['doc']})"
        )


def _gyration_problem(label: str, inertia: float, k: str, mass: float) -> str | None:
    """Why `inertia` [kg m^2] about pendulum k's CoM cannot go with its mass, or None."""
    rho = math.sqrt(inertia / mass)
    if GYRATION_MIN <= rho <= GYRATION_MAX:
        return None
    lo, hi = mass * GYRATION_MIN**2, mass * GYRATION_MAX**2
    return (
        f"{label} = {inertia:g} kg m^2 does not fit M{k} = {mass:g} kg: its radius of gyration "
        f"sqrt(I/M{k}) = {_metres(rho)} is outside [{_metres(GYRATION_MIN)}, "
        f"{_metres(GYRATION_MAX)}] (accepted for this mass: [{lo:.3g}, {hi:.3g}] kg m^2; "
        "kg cm^2 or g mm^2 given for kg m^2?)"
    )


def _metres(v: float) -> str:
    return f"{1e3 * v:.3g} mm" if v < 0.1 else f"{v:.3g} m"


def _check_gyration_of_fields(p: Params, k: str) -> None:
    mass = float(getattr(p, "M" + k))
    for axis in ("xx", "yy", "zz"):
        name = f"I{axis}{k}"
        problem = _gyration_problem(f"field '{name}'", float(getattr(p, name)), k, mass)
        if problem:
            raise ParamsError(problem)


def _check_damping(p: Params, k: str) -> None:
    c = float(getattr(p, "c" + k))
    crit = critical_damping(p, k)
    if c > DAMPING_RATIO_MAX * crit:
        raise ParamsError(
            f"field 'c{k}' = {c:g} N m s/rad overdamps pendulum {k} {c / crit:.3g} times "
            f"(critical damping 2 sqrt((Ixx{k} + M{k} l{k}^2) M{k} g l{k}) = {crit:.3g} N m s/rad); "
            f"accepted for these masses and lengths: [0, {DAMPING_RATIO_MAX * crit:.3g}] "
            f"N m s/rad ({DAMPING_RATIO_MAX:g} x critical)"
        )


def _check_coulomb(p: Params, k: str) -> None:
    fc = float(getattr(p, "fc" + k))
    hold = gravity_torque(p, k)
    if fc > COULOMB_RATIO_MAX * hold:
        raise ParamsError(
            f"field 'fc{k}' = {fc:g} N m is {fc / hold:.3g} x the gravity torque M{k} g l{k} = "
            f"{hold:.3g} N m of pendulum {k} held horizontal: it would stop anywhere near "
            f"hanging; accepted for this mass and length: [0, {COULOMB_RATIO_MAX * hold:.3g}] N m "
            f"({COULOMB_RATIO_MAX:g} x M{k} g l{k})"
        )


def _check_inertia_tensor(
    k: str, ixx: float, iyy: float, izz: float, ixz: float, mass: float | None = None
) -> None:
    """The tensor [[Ixx,0,Ixz],[0,Iyy,0],[Ixz,0,Izz]] must be one a rigid body can have (and,
    with `mass`, every principal moment must fit that mass)."""
    tensor = np.array([[ixx, 0.0, ixz], [0.0, iyy, 0.0], [ixz, 0.0, izz]])
    principal = np.linalg.eigvalsh(tensor)
    if principal[0] <= 0:
        raise ParamsError(
            f"pendulum {k}: inertia tensor (Ixx{k}, Iyy{k}, Izz{k}, Ixz{k}) is not positive definite "
            f"(smallest principal moment {principal[0]:.4g} kg m^2); |Ixz{k}| is too large"
        )
    a, b, c = principal
    if a + b < c * (1 - _TRIANGLE_SLACK):
        raise ParamsError(
            f"pendulum {k}: inertia tensor (Ixx{k}, Iyy{k}, Izz{k}, Ixz{k}) violates the triangle "
            f"inequality of principal moments ({a:.5g} + {b:.5g} < {c:.5g} kg m^2): no rigid body has it"
        )
    if mass is not None:
        problem = _gyration_problem(
            f"pendulum {k}: the smallest principal moment of (Ixx{k}, Izz{k}, Ixz{k})", a, k, mass
        )
        if problem:
            raise ParamsError(problem)
