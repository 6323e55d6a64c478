"""The design schema, declared once: every field of a design file, with its section, name,
type, unit, range, off value and one-line meaning.

Each section of a design file is a frozen dataclass below; each of its fields is declared by
`spec(...)` with everything the code needs to know of it. Reading a file, writing one, the
template `rdip design` writes, the validation, the canonical form the content hash is taken
of, `--set SECTION.KEY=VALUE` and the reference table of docs/design.md all iterate these
declarations (`FIELDS`); nothing else spells a key. A field's `off` value switches its
mechanism off (the paper's choice, the default); `written="set"` leaves a field at its off
value out of the canonical form, and `requires` names the field of the same section it means
nothing without (left out while that one is off), so that adding a field never changes the
hash of a design that does not use it.

State order of the weight vectors: theta, alpha, beta, theta_dot, alpha_dot, beta_dot,
int_theta (rdip.core.model.STATE_NAMES).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.feedback.estimator import W_RATES
from rdip.feedback.hold import Q_HOLD, R_HOLD
from rdip.feedback.latency import MAX_LATENCY
from rdip.feedback.tracking import Q_TRACK, R_TRACK
from rdip.feedforward.catalogue import U_MAX as MAX_DRIVE_LIMIT


class DesignError(RdipError, ValueError):
    """A design file or value is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Spec:
    """What the schema knows of one field. `kind`: number, count, flag, choice, vector (of
    `length` numbers) or margins (the per-transition margins table); [lo, hi] the accepted
    range of a number (of each entry of a vector), `lo_open` excluding lo; `off` the value
    that switches the mechanism off, accepted besides the range; `step` [the field's unit]:
    values must be whole multiples of it; `written`: "always", or "set" (only when not off);
    `requires`: the field of the same section this one means nothing without."""

    kind: str
    unit: str
    meaning: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    off: Any = None
    step: float | None = None
    choices: tuple[str, ...] = ()
    length: int = 0
    written: str = "always"
    requires: str | None = None


def spec(default, kind: str | None = None, **kw) -> Any:
    """A dataclass field declared with its Spec (`kind` from the default's type if not given)."""
    if kind is None:
        kind = {bool: "flag", int: "count", float: "number", str: "choice", tuple: "vector"}[
            type(default)
        ]
    if kind == "vector":
        kw.setdefault("length", len(default))
    return field(default=default, metadata={"spec": Spec(kind, **kw)})


def _diag(m: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.diag(m))


class _Section:
    """A section of the design file: valid however it was made (checked on construction)."""

    def __post_init__(self) -> None:
        check_section(self)


MARGIN_KEYS = ("theta_margin", "theta_dot_margin", "u_margin")
MAX_MARGIN = 0.5  # a margin takes at most half of a limit: the rest must still solve
# Parameter directions the adaptive filter may estimate: the rig's 21 parameters less g (a
# constant of nature) and the two Coulomb frictions (zero on the paper's rig, so no direction).
MAX_DIRECTIONS = 18
# The LQ weights' range: every Riccati design of the package (continuous and discrete hold,
# tracking recursion, adaptive extension) solves across it (tests/test_design.py flies its corners).
Q_MAX, R_MIN, R_MAX = 1e6, 1e-6, 1e6
NOISE_MIN, NOISE_MAX = 1e-6, 10.0  # rad/s per sample: the estimator's process noise on the rates


@dataclass(frozen=True)
class Hold(_Section):
    """[hold]: the LQ hold at every equilibrium."""

    q: tuple[float, ...] = spec(
        _diag(Q_HOLD), unit="1/state unit^2", lo=0.0, hi=Q_MAX,
        meaning="the diagonal of the hold's state weight Q, in state order",
    )  # fmt: skip
    r: float = spec(
        float(R_HOLD[0, 0]), unit="s^4/rad^2", lo=R_MIN, hi=R_MAX,
        meaning="the hold's input weight R on the arm acceleration",
    )  # fmt: skip
    coulomb_compensation: float = spec(
        0.0, unit="-", lo=0.0, hi=10.0, lo_open=True, off=0.0, written="set",
        meaning="> 0: the holds estimate a Coulomb friction in pendulum joint 2 and cancel this "
        "multiple of its effect (rdip.feedback.friction)",
    )  # fmt: skip

    @property
    def Q(self) -> np.ndarray:
        return np.diag(np.asarray(self.q, dtype=float))

    @property
    def R(self) -> np.ndarray:
        return np.array([[float(self.r)]])


@dataclass(frozen=True)
class Tracking(_Section):
    """[tracking]: the time-varying LQ tracking along each transition."""

    q: tuple[float, ...] = spec(
        _diag(Q_TRACK), unit="1/state unit^2", lo=0.0, hi=Q_MAX,
        meaning="the diagonal of the tracking's state weight Q, in state order",
    )  # fmt: skip
    r: float = spec(
        float(R_TRACK[0, 0]), unit="s^4/rad^2", lo=R_MIN, hi=R_MAX,
        meaning="the tracking's input weight R on the arm acceleration",
    )  # fmt: skip
    terminal_scale: float = spec(
        1.0, unit="-", lo=1e-3, hi=1e3,
        meaning="the terminal weight P(T): this multiple of the end equilibrium's hold Riccati "
        "matrix",
    )  # fmt: skip

    @property
    def Q(self) -> np.ndarray:
        return np.diag(np.asarray(self.q, dtype=float))

    @property
    def R(self) -> np.ndarray:
        return np.array([[float(self.r)]])


@dataclass(frozen=True)
class Estimator(_Section):
    """[estimator]: the Kalman filter on the encoder angles, and adaptive tracking."""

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
class Feedforward(_Section):
    """[feedforward]: the limits the feedforward is solved within, and the rule that keeps one
    of several verified solutions. Margins are fractions of the catalogue's limits kept free
    for feedback."""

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
        (), kind="margins", unit="-", lo=0.0, hi=MAX_MARGIN, off=(), written="set",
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
class Controller(_Section):
    """[controller]: the controller's command limits, the drive's lag and latency."""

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
    "hold": Hold,
    "tracking": Tracking,
    "estimator": Estimator,
    "feedforward": Feedforward,
    "controller": Controller,
}
# Keys of earlier versions of the schema, with the one value still read (the mechanism off):
# run folders and design files written with them load unchanged (docs/notes/2026-12-24-consolidation.md).
RETIRED = {"hold.robust_level": 0.0, "estimator.parameter_carry": False}


@dataclass(frozen=True)
class FieldInfo:
    section: str
    name: str
    default: Any
    spec: Spec

    @property
    def key(self) -> str:
        return f"{self.section}.{self.name}"


def fields_of(section: str) -> tuple[FieldInfo, ...]:
    cls = SECTIONS[section]
    return tuple(
        FieldInfo(section, f.name, f.default, f.metadata["spec"]) for f in dataclasses.fields(cls)
    )


FIELDS: tuple[FieldInfo, ...] = tuple(f for s in SECTIONS for f in fields_of(s))
FIELD = {f.key: f for f in FIELDS}


# ---- values ------------------------------------------------------------------------------------


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def range_text(f: FieldInfo) -> str:
    """The accepted values of field `f`, in words (the error messages and the docs' table)."""
    s = f.spec
    if s.kind == "flag":
        return "true or false"
    if s.kind == "choice":
        return " or ".join(f'"{c}"' for c in s.choices)
    lo = "(" if s.lo_open else "["
    rng = f"{lo}{_fmt(s.lo)}, {_fmt(s.hi)}]"
    if s.kind == "count":
        rng = f"{_fmt(s.lo)} .. {_fmt(s.hi)}"
    if s.step is not None:
        rng += f" in whole steps of {_fmt(s.step)}"
    if s.kind == "vector":
        return f"{s.length} numbers, each in {rng}"
    if s.kind == "margins":
        return (
            f"a table of transition numbers >= 1, each a table of {', '.join(MARGIN_KEYS)} in {rng}"
        )
    off = s.off is not None and not (s.lo <= s.off <= s.hi and not (s.lo_open and s.off == s.lo))
    return ("0 (off) or " if off and s.off == 0 else "") + rng


def _in_range(s: Spec, v: float) -> bool:
    if not math.isfinite(v):
        return False
    above = v > s.lo if s.lo_open else v >= s.lo
    if not (above and v <= s.hi):
        return False
    return s.step is None or abs(v / s.step - round(v / s.step)) < 1e-9


def parse_value(f: FieldInfo, v: Any) -> Any:
    """The value of field `f` read from a file (or --set) as the section holds it; DesignError
    naming the field and what it expects."""
    s = f.spec
    where = f"[{f.section}] {f.name}"

    def bad(what: str):
        return DesignError(f"{where} must be {what}, got {v!r}")

    if s.kind == "flag":
        if not isinstance(v, bool):
            raise bad("true or false")
        return v
    if s.kind == "choice":
        if v not in s.choices:
            raise bad(f"one of {', '.join(s.choices)}")
        return v
    if s.kind == "count":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad(f"a whole number, {range_text(f)}")
        if v != s.off and not (s.lo <= v <= s.hi):
            raise bad(range_text(f))
        return v
    if s.kind == "number":
        if not _is_number(v):
            raise bad(f"a number, {range_text(f)}")
        v = float(v)
        if v != s.off and not _in_range(s, v):
            raise DesignError(f"{where} must be {range_text(f)}, got {v:g}")
        return v
    if s.kind == "vector":
        if not isinstance(v, list | tuple) or len(v) != s.length or not all(map(_is_number, v)):
            raise bad(f"a list of {s.length} numbers")
        out = tuple(float(x) for x in v)
        if not all(_in_range(s, x) for x in out):
            raise DesignError(f"{where} must be {range_text(f)}, got {[_fmt(x) for x in out]}")
        return out
    if s.kind == "margins":
        return _parse_margins(f, v)
    raise AssertionError(s.kind)


def _parse_margins(f: FieldInfo, table) -> tuple:
    """{"N": {margin key: value}} as the Feedforward section holds it (sorted by number)."""
    where = f"[{f.section}] {f.name}"
    if isinstance(table, tuple):  # already parsed (a Feedforward built in code)
        table = {str(n): dict(kv) for n, kv in table}
    if not isinstance(table, dict):
        raise DesignError(
            f"{where} must be a table of transition numbers, e.g. "
            f'{{ "12" = {{ theta_margin = 0.2 }} }}, got {table!r}'
        )
    out = {}
    for key, kv in table.items():
        if not str(key).isdigit() or int(key) < 1:
            raise DesignError(f"{where}: {key!r} is not a transition number >= 1")
        if not isinstance(kv, dict) or not kv:
            raise DesignError(f"{where}.{key} must be a table of margins, got {kv!r}")
        unknown = sorted(set(kv) - set(MARGIN_KEYS))
        if unknown:
            raise DesignError(
                f"{where}.{key}: unknown key {unknown[0]!r} (expected one of "
                f"{', '.join(MARGIN_KEYS)})"
            )
        vals = []
        for k in sorted(kv):
            v = kv[k]
            if not (_is_number(v) and _in_range(f.spec, float(v))):
                raise DesignError(f"{where}.{key}.{k} must be in [0, {MAX_MARGIN}], got {v!r}")
            vals.append((k, float(v)))
        if int(key) in out:
            raise DesignError(f"{where}: transition {int(key)} appears twice")
        out[int(key)] = tuple(vals)
    return tuple(sorted(out.items()))


def check_section(obj) -> None:
    """Validate every field of a section object (its __post_init__ for ones built in code)."""
    section = next(n for n, cls in SECTIONS.items() if isinstance(obj, cls))
    for f in fields_of(section):
        v = getattr(obj, f.name)
        parsed = parse_value(f, list(v) if f.spec.kind == "vector" else v)
        if parsed != v and not (f.spec.kind == "number" and parsed == float(v)):
            object.__setattr__(obj, f.name, parsed)


def fields_table() -> str:
    """Every field as a Markdown table: key, default (the paper's), off value, unit, accepted
    values, meaning (`rdip design --fields`; docs/design.md's reference)."""

    def show(v) -> str:
        if v is None:
            return "-"
        if isinstance(v, tuple):
            return "[" + ", ".join(_fmt(x) for x in v) + "]" if v else "{}"
        if isinstance(v, bool):
            return "true" if v else "false"
        return f'"{v}"' if isinstance(v, str) else _fmt(v)

    rows = ["| field | default | off | unit | accepted | meaning |", "|---|---|---|---|---|---|"]
    for f in FIELDS:
        need = f" (with {f.section}.{f.spec.requires} > 0)" if f.spec.requires else ""
        rows.append(
            f"| `{f.key}` | {show(f.default)} | {show(f.spec.off)} | {f.spec.unit} | "
            f"{range_text(f)} | {(f.spec.meaning + need).replace(chr(124), chr(92) + chr(124))} |"
        )
    return "\n".join(rows) + "\n"


def is_off(f: FieldInfo, v: Any) -> bool:
    return f.spec.off is not None and v == f.spec.off


def section_dict(obj, section: str) -> dict[str, Any]:
    """The section as the file writes it and the hash takes it (the module docstring's rules)."""
    out = {}
    for f in fields_of(section):
        v = getattr(obj, f.name)
        if f.spec.requires is not None:
            if is_off(FIELD[f"{section}.{f.spec.requires}"], getattr(obj, f.spec.requires)):
                continue
        if f.spec.written == "set" and is_off(f, v):
            continue
        if f.spec.kind == "vector":
            v = list(v)
        elif f.spec.kind == "margins":
            v = {str(n): dict(kv) for n, kv in v}
        out[f.name] = v
    return out


def parse_section(section: str, table: Any, source: str):
    """A section object from its TOML table; unknown keys refused by name, retired keys read at
    their one value."""
    if not isinstance(table, dict):
        raise DesignError(f"{source}: [{section}] must be a table, got {table!r}")
    names = {f.name: f for f in fields_of(section)}
    kw = {}
    for key, v in table.items():
        retired = RETIRED.get(f"{section}.{key}", _NO)
        if retired is not _NO:
            if v != retired or type(v) is not type(retired):
                raise DesignError(
                    f"{source}: [{section}] {key} was retired (only {_toml(retired)}, its off "
                    "value, is still read; docs/design.md)"
                )
            continue
        if key not in names:
            raise DesignError(
                f"{source} [{section}]: unknown key {key!r} (expected one of {', '.join(names)})"
            )
        try:
            kw[key] = parse_value(names[key], v)
        except DesignError as e:
            raise DesignError(f"{source}: {e}") from None
    return SECTIONS[section](**kw)


_NO = object()


def _toml(v) -> str:
    return "true" if v is True else "false" if v is False else _fmt(v)
