"""What every plant is and what separates a simulated rig from the ideal model.

`Plant` is the protocol the experiment loop flies: the built-in rig (`rdip.rig.simulated`), the
MuJoCo rig (`rdip.rig.mujoco`) and, later, a real rig behind a link all offer it.

`PlantProfile` says how hardware-faithful a simulated plant is: the inner acceleration loop of
the motor as a first-order lag with time constant `lag` [s], a saturation `accel_limit`
[rad/s^2] and a gain `actuator_gain` on the command; encoders quantised to 2 pi / CPR
(`rdip.core.hardware`), optionally with Gaussian noise and zero offsets, drawn from a seeded
numpy Generator; the computation delay of the controller in samples and a further delay the
controller does not know of (both applied by the experiment loop); the mismatch of the plant's
parameters; Coulomb friction in the pendulum joints beyond the plant's `Params`; and pushes
(joint-rate kicks at given times). Every field's default is the plant of before these existed,
to the bit.

Profiles:
    ideal  exact model, no quantisation, no delay, no lag, no noise
    rig    quantisation, one-sample delay, 3 ms actuator lag, 120 rad/s^2 actuator saturation,
           every physical parameter perturbed uniformly within +-3 % (seeded), encoder zero
           offsets within +-RIG_ENCODER_OFFSET (seeded) and Coulomb friction RIG_COULOMB

The rig's offsets and friction (docs/reference/model.md#the-rig-profiles-imperfections):
  - zero offsets: a real rig zeroes its pendulum encoders with the pendulums hanging at rest, so
    the zero is off by the reading's rounding (half a count) and by how well the pendulum came
    to rest (Coulomb friction lets it stop anywhere within fc / (M g l) of vertical, and it is
    rarely waited for); one count either way is the usual outcome. One bound serves both
    encoders: the geometric mean of their counts, 2 pi / sqrt(8192 x 4096) = 1.08 mrad, is
    1.4 counts of pendulum 1's encoder and 0.7 of pendulum 2's.
  - Coulomb friction: the paper identifies only viscous friction, c1 = 2.41e-6 and
    c2 = 1.09e-6 N m s/rad. Ball bearings and an encoder on each joint also have a
    rate-independent torque; RIG_COULOMB = (1e-5, 5e-6) N m equals c1 x 4.1 rad/s and
    c2 x 4.6 rad/s, the viscous torque at the rates of a swing, so either law alone removes
    about as much energy in a swing. The controller's design model does not know it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol, runtime_checkable

import numpy as np

from rdip.core.errors import ParamsError, RdipError, choose
from rdip.core.hardware import ENCODER_CPR, ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.params import OPTIONAL_FIELDS, Params

MAX_EXTRA_DELAY = 50  # samples (50 ms): beyond it no controller holds an upright pendulum
PUSH_RATE_INDEX = {1: 4, 2: 5}  # joint -> its rate in the state (alpha_dot, relative beta_dot)
RIG_ENCODER_OFFSET = 2 * math.pi / math.sqrt(ENCODER_CPR[1] * ENCODER_CPR[2])  # rad, 1.08e-3
RIG_COULOMB = (1.0e-5, 5.0e-6)  # N m (module docstring)


@runtime_checkable
class Plant(Protocol):
    """A rig the controller can fly, one 1 kHz sample at a time."""

    @property
    def state(self) -> np.ndarray:
        """The true state (7,) [rad, rad/s, rad s] (what a simulation knows; logged only)."""
        ...

    @property
    def u_actual(self) -> float:
        """The arm acceleration the actuator delivers now [rad/s^2]."""
        ...

    def measure(self) -> np.ndarray:
        """The encoder angles (theta, alpha, beta) [rad] of the current sample, shape (3,)."""
        ...

    def step(self, u_cmd: float) -> None:
        """Hold the arm acceleration command u_cmd [rad/s^2] for one sample."""
        ...


@dataclass(frozen=True)
class Push:
    """A short push on a pendulum, modelled as an impulse: at the first sample at or after
    `t` [s] the rate of `joint` (1: pendulum 1, alpha_dot; 2: pendulum 2, the relative
    beta_dot) jumps by `dv` [rad/s]."""

    t: float
    joint: int
    dv: float

    def __post_init__(self) -> None:
        if not (isinstance(self.t, int | float) and math.isfinite(self.t) and self.t >= 0):
            raise RdipError(f"push: t must be a time >= 0 s, got {self.t!r}")
        if self.joint not in (1, 2) or isinstance(self.joint, bool):
            raise RdipError(f"push: joint must be 1 (alpha) or 2 (beta), got {self.joint!r}")
        if not (isinstance(self.dv, int | float) and math.isfinite(self.dv)):
            raise RdipError(f"push: dv must be a finite rate change in rad/s, got {self.dv!r}")

    @property
    def step(self) -> int:
        """The sample it acts at: the first k with k dt >= t (t = 0.3 s is sample 300, not
        301 for the rounding of 0.3 / dt)."""
        return max(0, math.ceil(self.t / SAMPLE_PERIOD - 1e-6))

    def as_dict(self) -> dict:
        return {"t": float(self.t), "joint": int(self.joint), "dv": float(self.dv)}


@dataclass(frozen=True)
class PlantProfile:
    """What separates the simulated rig from the ideal model (module docstring). Units: lag,
    s; accel_limit, rad/s^2; noise_std and encoder_offset, rad; coulomb, N m (joints 1, 2);
    delays in samples of SAMPLE_PERIOD."""

    name: str
    quantise: bool = False
    delay_steps: int = 0
    lag: float = 0.0
    accel_limit: float = np.inf
    noise_std: float = 0.0
    mismatch: float = 0.0
    substeps: int = 4
    # Coulomb friction of the pendulum joints beyond the plant's Params (unknown to the
    # controller's design model): the plant integrates fc1 + coulomb[0], fc2 + coulomb[1].
    coulomb: tuple[float, float] = (0.0, 0.0)
    # Bound of the two pendulum encoders' zero offsets: each plant draws them once, uniformly
    # in [-bound, bound], and adds them to the true angles (the arm's is zeroed at the start).
    encoder_offset: float = 0.0
    actuator_gain: float = 1.0  # the drive delivers gain x the command (before limit and lag)
    # Samples by which commands reach the drive later than the controller believes, on top of
    # delay_steps (which it compensates); applied by the experiment loop.
    extra_delay_steps: int = 0
    pushes: tuple[Push, ...] = ()

    def __post_init__(self) -> None:
        c = tuple(self.coulomb)
        if len(c) != 2 or not all(_number(v) and v >= 0 for v in c):
            raise RdipError(f"profile {self.name!r}: coulomb must be two torques >= 0 N m, got {c}")
        object.__setattr__(self, "coulomb", tuple(float(v) for v in c))
        if not (_number(self.encoder_offset) and self.encoder_offset >= 0):
            raise RdipError(
                f"profile {self.name!r}: encoder_offset must be a bound >= 0 rad, got "
                f"{self.encoder_offset!r}"
            )
        if not (_number(self.actuator_gain) and self.actuator_gain > 0):
            raise RdipError(
                f"profile {self.name!r}: actuator_gain must be > 0, got {self.actuator_gain!r}"
            )
        d = self.extra_delay_steps
        if (
            isinstance(d, bool)
            or not isinstance(d, int | np.integer)
            or not 0 <= d <= MAX_EXTRA_DELAY
        ):
            raise RdipError(
                f"profile {self.name!r}: extra_delay_steps must be an integer in "
                f"[0, {MAX_EXTRA_DELAY}] samples, got {d!r}"
            )
        pushes = tuple(self.pushes)
        if not all(isinstance(p, Push) for p in pushes):
            raise RdipError(f"profile {self.name!r}: pushes must be Push objects")
        object.__setattr__(self, "pushes", pushes)

    @property
    def loop_delay(self) -> int:
        """Samples between a command and the drive, as the loop applies them: one for the
        computation delay (if any) plus the extra delay."""
        return int(bool(self.delay_steps)) + int(self.extra_delay_steps)

    def as_dict(self) -> dict:
        """Every field, JSON-ready (coulomb a list, pushes a list of {t, joint, dv}): what run
        folders record as the plant's profile."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["coulomb"] = list(self.coulomb)
        out["pushes"] = [p.as_dict() for p in self.pushes]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> PlantProfile:
        """The profile `as_dict` wrote. A field it lacks (a run folder written before the field
        existed) takes its default, which is the plant of then."""
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise RdipError(f"unknown profile field {unknown[0]!r} (expected {', '.join(names)})")
        values = dict(data)
        if "coulomb" in values:
            values["coulomb"] = tuple(values["coulomb"])
        try:
            values["pushes"] = tuple(Push(**p) for p in values.get("pushes", ()))
        except TypeError:
            raise RdipError(
                f"profile pushes: expected {{t, joint, dv}} each, got {data['pushes']!r}"
            ) from None
        return cls(**values)


def _number(v) -> bool:
    return (
        isinstance(v, int | float | np.floating | np.integer)
        and not isinstance(v, bool)
        and math.isfinite(v)
    )


PROFILES = {
    "ideal": PlantProfile("ideal"),
    "rig": PlantProfile(
        "rig",
        quantise=True,
        delay_steps=1,
        lag=0.003,
        accel_limit=120.0,
        mismatch=0.03,
        coulomb=RIG_COULOMB,
        encoder_offset=RIG_ENCODER_OFFSET,
    ),
}


def get_profile(name: str) -> PlantProfile:
    return choose(PROFILES, name, "profile")


def perturbed_params(params: Params, fraction: float, rng: np.random.Generator) -> Params:
    """Every physical parameter (not g) scaled by an independent uniform factor in
    [1 - fraction, 1 + fraction]; redrawn until the inertia tensors stay physical. An optional
    field at 0 (no Coulomb friction) draws nothing, so the random stream is the one of before."""
    if fraction <= 0:
        return params
    fixed = {"g"} | {n for n in OPTIONAL_FIELDS if getattr(params, n) == 0.0}
    for _ in range(1000):
        values = {
            n: v * (1 + rng.uniform(-fraction, fraction)) if n not in fixed else v
            for n, v in params.as_dict().items()
        }
        try:
            return Params(**values)
        except ParamsError:
            continue
    raise RdipError(f"could not draw physical parameters within +-{100 * fraction:g} %")


def rig_params(params: Params, profile: PlantProfile) -> Params:
    """The parameters a simulated rig integrates: `params` with the profile's Coulomb friction
    added to fc1, fc2 (`params` itself when there is none). Not range-checked: a simulated
    rig may have more friction than any parameter file accepts."""
    if profile.coulomb == (0.0, 0.0):
        return params
    fc = {
        f"fc{k}": getattr(params, f"fc{k}") + c for k, c in zip("12", profile.coulomb, strict=True)
    }
    return Params.without_ranges(**(params.as_dict() | fc))


def encoder_offsets(profile: PlantProfile, rng: np.random.Generator) -> np.ndarray | None:
    """The zero offsets (3,) [rad] of (theta, alpha, beta) a plant draws once at construction:
    (0, U(-b, b), U(-b, b)) with b = profile.encoder_offset; None (nothing drawn, so the random
    stream is unchanged) when b = 0."""
    b = profile.encoder_offset
    if b <= 0:
        return None
    return np.concatenate([[0.0], rng.uniform(-b, b, 2)])


def read_encoders(
    angles: np.ndarray,
    profile: PlantProfile,
    rng: np.random.Generator,
    offsets: np.ndarray | None = None,
):
    """What the encoders report for the true angles (theta, alpha, beta) [rad]: the zero
    offsets (`encoder_offsets`), optional Gaussian noise, then quantisation to 2 pi / CPR.
    Shared by every simulated plant."""
    y = np.array(angles, dtype=float)
    if offsets is not None:
        y = y + offsets
    if profile.noise_std > 0:
        y = y + rng.normal(0.0, profile.noise_std, 3)
    if profile.quantise:
        y = np.round(y / ENCODER_RESOLUTION) * ENCODER_RESOLUTION
    return y


def push_table(profile: PlantProfile) -> dict[int, list[tuple[int, float]]]:
    """{sample k: [(state index of the joint rate, dv), ...] in the profile's order}: what a
    plant adds to its state when it reaches sample k (k = 0: at construction)."""
    table: dict[int, list[tuple[int, float]]] = {}
    for p in profile.pushes:
        table.setdefault(p.step, []).append((PUSH_RATE_INDEX[p.joint], float(p.dv)))
    return table


def apply_pushes(x: np.ndarray, table: dict, k: int) -> None:
    """Add the pushes of sample k to the state x (in place; a 7-state or the 8-state with
    u_actual)."""
    for i, dv in table.get(k, ()):
        x[i] = x[i] + dv
