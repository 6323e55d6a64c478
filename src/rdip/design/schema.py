"""The design schema, declared once: every field of a design file, with its section, name,
type, unit, range, off value and one-line meaning.

Each section of a design file is a frozen dataclass below; each of its fields is declared by
`spec(...)` with everything the code needs to know of it. Reading a file, writing one, the
template `rdip design` writes, the validation, the canonical form the content hash is taken
of, `--set SECTION.KEY=VALUE` and the reference table of docs/reference/design.md all iterate these
declarations (`FIELDS`; the machinery: rdip.design.fields); nothing else spells a key. A field's `off` value switches its
mechanism off (the paper's choice, the default); `written="set"` leaves a field at its off
value out of the canonical form, and `requires` names the field of the same section it means
nothing without (left out while that one is off), so that adding a field never changes the
hash of a design that does not use it.

State order of the weight vectors: theta, alpha, beta, theta_dot, alpha_dot, beta_dot,
int_theta (rdip.core.model.STATE_NAMES).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.design.fields import DesignError, FieldInfo, Section, fields_of, spec
from rdip.design.fields import fields_table as _table
from rdip.feedback.estimator import W_RATES
from rdip.feedback.hold import Q_HOLD, R_HOLD
from rdip.feedback.latency import MAX_LATENCY
from rdip.feedback.tracking import Q_TRACK, R_TRACK
from rdip.feedforward.catalogue import U_MAX as MAX_DRIVE_LIMIT

__all__ = ["FIELD", "FIELDS", "RETIRED", "SECTIONS", "DesignError", "fields_table"]


def _diag(m: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.diag(m))


MARGIN_KEYS = ("theta_margin", "theta_dot_margin", "u_margin")
MAX_MARGIN = 0.5  # a margin takes at most half of a limit: the rest must still solve
# Parameter directions the adaptive filter may estimate: the rig's 21 parameters less g (a
# constant of nature) and the two Coulomb frictions (zero on the paper's rig, so no direction).
MAX_DIRECTIONS = 18
# The LQ weights' range: every Riccati design of the package (continuous and discrete hold,
# tracking recursion, adaptive extension) solves across it (tests/test_design.py flies its corners).
Q_MAX, R_MIN, R_MAX = 1e6, 1e-6, 1e6
NOISE_MIN, NOISE_MAX = 1e-6, 10.0  # rad/s per sample: the estimator's process noise on the rates


def _q(default, whose: str):
    return spec(
        _diag(default), unit="1/state unit^2", lo=0.0, hi=Q_MAX,
        meaning=f"the diagonal of {whose} state weight Q, in state order",
    )  # fmt: skip


def _r(default, whose: str):
    return spec(
        float(default[0, 0]), unit="s^4/rad^2", lo=R_MIN, hi=R_MAX,
        meaning=f"{whose} input weight R on the arm acceleration",
    )  # fmt: skip


class _Weights:
    """The LQ weight matrices of a section with `q` (7,) and `r`: Q (7, 7), R (1, 1)."""

    @property
    def Q(self) -> np.ndarray:
        return np.diag(np.asarray(self.q, dtype=float))

    @property
    def R(self) -> np.ndarray:
        return np.array([[float(self.r)]])


@dataclass(frozen=True)
class Hold(_Weights, Section):
    """[hold]: the LQ hold at every equilibrium."""

    SECTION = "hold"

    q: tuple[float, ...] = _q(Q_HOLD, "the hold's")
    r: float = _r(R_HOLD, "the hold's")
    coulomb_compensation: float = spec(
        0.0, unit="-", lo=0.0, hi=10.0, lo_open=True, off=0.0, written="set",
        meaning="> 0: the holds estimate a Coulomb friction in pendulum joint 2 and cancel this "
        "multiple of its effect (rdip.feedback.friction)",
    )  # fmt: skip


@dataclass(frozen=True)
class Tracking(_Weights, Section):
    """[tracking]: the time-varying LQ tracking along each transition."""

    SECTION = "tracking"

    q: tuple[float, ...] = _q(Q_TRACK, "the tracking's")
    r: float = _r(R_TRACK, "the tracking's")
    terminal_scale: float = spec(
        1.0, unit="-", lo=1e-3, hi=1e3,
        meaning="the terminal weight P(T): this multiple of the end equilibrium's hold Riccati "
        "matrix",
    )  # fmt: skip


@dataclass(frozen=True)
class Estimator(Section):
    """[estimator]: the Kalman filter on the encoder angles, and adaptive tracking."""

    SECTION = "estimator"

    rate_noise: tuple[float, ...] = spec(
        tuple(float(w) for w in W_RATES), unit="rad/s", lo=NOISE_MIN, hi=NOISE_MAX,
        meaning="process noise per sample on theta_dot, alpha_dot, beta_dot",
    )  # fmt: skip
    parameter_directions: int = spec(
        0, unit="-", lo=1, hi=MAX_DIRECTIONS, off=0, written="set",
        meaning="> 0: adaptive tracking: the filter estimates this many directions of the "
        "rig's parameter errors along each transition and the law compensates them",
    )  # fmt: skip
    parameter_level: float = spec(
        0.05, unit="-", lo=0.0, hi=0.5, lo_open=True, requires="parameter_directions",
        meaning="the estimate's prior: parameter errors of +-this (relative)",
    )  # fmt: skip
    parameter_rate_noise: tuple[float, ...] = spec(
        tuple(float(w) / 10 for w in W_RATES), unit="rad/s", lo=NOISE_MIN, hi=NOISE_MAX,
        requires="parameter_directions",
        meaning="the rates' process noise while adaptive (the model's error is then mostly in "
        "the estimated directions)",
    )  # fmt: skip
    parameter_bound: float = spec(
        0.0, unit="-", lo=0.0, hi=1.0, lo_open=True, off=0.0, written="set",
        requires="parameter_directions",
        meaning="> 0: the estimate is projected onto |c| <= this after each update (relative)",
    )  # fmt: skip

    @property
    def adaptive(self) -> bool:
        return self.parameter_directions > 0


@dataclass(frozen=True)
class Feedforward(Section):
    """[feedforward]: the limits the feedforward is solved within, and the rule that keeps one
    of several verified solutions. Margins are fractions of the catalogue's limits kept free
    for feedback."""

    SECTION = "feedforward"

    theta_margin: float = spec(
        0.0, unit="-", lo=0.0, hi=MAX_MARGIN, off=0.0,
        meaning="fraction of each transition's theta limit the feedforward leaves free",
    )  # fmt: skip
    theta_dot_margin: float = spec(
        0.0, unit="-", lo=0.0, hi=MAX_MARGIN, off=0.0,
        meaning="fraction of each transition's theta_dot limit the feedforward leaves free",
    )  # fmt: skip
    u_margin: float = spec(
        0.0, unit="-", lo=0.0, hi=MAX_MARGIN, off=0.0,
        meaning="fraction of each transition's u limit the feedforward leaves free",
    )  # fmt: skip
    candidate: str = spec(
        "energy", unit="-", choices=("energy", "tube"), off="energy",
        meaning='"energy": the cheapest verified solution; "tube": the one whose linearised '
        "closed loop strays least under parameter errors",
    )  # fmt: skip
    max_price: float = spec(
        1.0, unit="-", lo=0.0, hi=10.0,
        meaning="tube rule: only among the solutions costing at most (1 + this) x the cheapest",
    )  # fmt: skip
    transitions: tuple[tuple[int, tuple[tuple[str, float], ...]], ...] = spec(
        (), kind="margins", unit="-", lo=0.0, hi=MAX_MARGIN, off=(), written="set", keys=MARGIN_KEYS,
        meaning='margins of single transitions by number, e.g. {"12" = {theta_margin = 0.2}}: '
        "they replace the ones above there",
    )  # fmt: skip

    def margins(self, number: int) -> tuple[float, float, float]:
        """(theta, theta_dot, u) margins of transition `number` (fractions of its limits)."""
        own = dict(dict(self.transitions).get(number, ()))
        return tuple(float(own.get(k, getattr(self, k))) for k in MARGIN_KEYS)

    @property
    def has_margins(self) -> bool:
        own = [v for _, kv in self.transitions for _, v in kv]
        return max(self.theta_margin, self.theta_dot_margin, self.u_margin, *own) > 0


@dataclass(frozen=True)
class Controller(Section):
    """[controller]: the controller's command limits, the drive's lag and latency."""

    SECTION = "controller"

    command_limit: float = spec(
        1.0, unit="-", lo=1.0, hi=10.0, off=1.0,
        meaning="the |u| clip as a multiple of each transition's catalogue u limit",
    )  # fmt: skip
    drive_lag: float = spec(
        0.0, unit="s", lo=0.0, hi=0.05, off=0.0, written="set",
        meaning="the drive's first-order lag the transitions' feedforward leads by",
    )  # fmt: skip
    drive_limit: float = spec(
        0.0, unit="rad/s^2", lo=1.0, hi=MAX_DRIVE_LIMIT, off=0.0, written="set",
        meaning="> 0: the most the rig's drive delivers; no command (and no braking the "
        "supervisor counts on) exceeds it",
    )  # fmt: skip
    latency_max: float = spec(
        0.0, unit="s", lo=SAMPLE_PERIOD, hi=MAX_LATENCY * SAMPLE_PERIOD, off=0.0,
        step=SAMPLE_PERIOD, written="set",
        meaning="> 0: the controller estimates a command latency it was not told of, up to "
        "this, from the arm's response",
    )  # fmt: skip


SECTIONS: dict[str, type] = {
    cls.SECTION: cls for cls in (Hold, Tracking, Estimator, Feedforward, Controller)
}
# Keys of earlier versions of the schema, with the one value still read (the mechanism off):
# run folders and design files written with them load unchanged (docs/reference/design.md).
RETIRED = {"hold.robust_level": 0.0, "estimator.parameter_carry": False}
FIELDS: tuple[FieldInfo, ...] = tuple(f for cls in SECTIONS.values() for f in fields_of(cls))
FIELD = {f.key: f for f in FIELDS}


def fields_table() -> str:
    """Every field of the schema as a Markdown table (`rdip design --fields`; docs/reference/design.md)."""
    return _table(FIELDS)
