"""The `Design` of a tour and its TOML file (the one owner of the design-file format).

    format = "rdip-design"      # required
    version = 1                 # required
    name = "robust"
    description = "..."

    [hold]                      # LQ hold at every equilibrium: Q diag (7), R
    q = [10.0, 300.0, 500.0, 1.0, 10.0, 40.0, 10.0]
    r = 1.0
    coulomb_compensation = 0.0  # > 0: the holds estimate a Coulomb friction in pendulum joint 2
                                # and cancel this multiple of it (rdip.feedback.friction)
    robust_level = 0.0          # > 0: each hold's gain is the LQR gain rescaled to keep the hold
                                # stable with every parameter within +-this (rdip.feedback.robust_hold)

    [tracking]                  # time-varying LQ along each transition
    q = [1.0, 300.0, 500.0, 1.0, 1.0, 1.0, 1.0]
    r = 1.0
    terminal_scale = 1.0        # P(T) = terminal_scale x the hold's Riccati matrix

    [estimator]
    rate_noise = [3e-3, 3e-2, 3e-2]   # process noise per sample on the rates [rad/s]
    parameter_directions = 0    # > 0: adaptive tracking, estimating that many directions of
                                # the parameter errors along each transition (and compensating)
    parameter_level = 0.05      # their prior: +-5 % (relative)
    parameter_rate_noise = [3e-4, 3e-3, 3e-3]   # the rates' process noise while adaptive
    parameter_carry = false     # true: one set of directions for the tour, the estimate carried
    parameter_bound = 0.0       # > 0: the estimate is projected onto |c| <= this (relative)

    [feedforward]               # fractions of the catalogue's limits kept free for feedback
    theta_margin = 0.0
    theta_dot_margin = 0.0
    u_margin = 0.0
    candidate = "energy"        # "energy": the cheapest verified solution; "tube": the one whose
                                # linearised closed loop strays least under parameter errors
    max_price = 1.0             # tube: among the solutions costing at most (1 + max_price) x
                                # the cheapest verified one
    transitions = {}            # margins of single transitions by catalogue number, e.g.
                                # { "12" = { theta_margin = 0.2 } }: replace the ones above there

    [controller]
    command_limit = 1.0         # |u| clip as a multiple of the catalogue's u limit
    drive_lag = 0.0             # [s] the drive's lag the transitions' feedforward leads by
    drive_limit = 0.0           # > 0: [rad/s^2] the most the rig's drive delivers; no command
                                # (and no braking the supervisor counts on) exceeds it
    latency_max = 0.0           # > 0: [s] the controller estimates a command latency it was
                                # not told of, 0 .. this (at most 0.02), from the arm's response

State order of q: theta, alpha, beta, theta_dot, alpha_dot, beta_dot, int_theta
(rdip.core.model.STATE_NAMES). Every section and key may be left out (its default, the paper's
choice, applies) but `format` and `version`; unknown keys are refused by name.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.fileio import atomic_write_text
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import NX, STATE_NAMES
from rdip.design.names import DEFAULT_DESIGN, design_names
from rdip.feedback.hold import Q_HOLD, R_HOLD
from rdip.feedback.latency import MAX_LATENCY
from rdip.feedback.schedule import W_RATES
from rdip.feedback.tracking import Q_TRACK, R_TRACK
from rdip.feedforward.catalogue import U_MAX as MAX_DRIVE_LIMIT

FORMAT = "rdip-design"
VERSION = 1
CANDIDATE_RULES = ("energy", "tube")
TOP_KEYS = (
    "format",
    "version",
    "name",
    "description",
    "hold",
    "tracking",
    "estimator",
    "feedforward",
    "controller",
)
# Parameter directions the adaptive filter may estimate: the rig's 21 parameters less g (a
# constant of nature) and the two Coulomb frictions (zero on the paper's rig, so no direction).
MAX_DIRECTIONS = 18
MAX_MARGIN = 0.5  # a margin takes at most half of a limit: the rest must still solve
MAX_DRIVE_LAG = 0.05  # s: beyond it a first-order lead no longer describes the drive
MAX_COULOMB_COMPENSATION = 10.0  # beyond it the compensation is a relay of its own
MAX_ROBUST_LEVEL = 0.25  # the hold's linearisation is not a model of rigs further off


class DesignError(RdipError, ValueError):
    """A design file or value is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class WeightsDesign:
    """LQ weights: q (7,) the diagonal of Q in STATE_NAMES order, r the input weight."""

    q: tuple[float, ...]
    r: float = 1.0

    @property
    def Q(self) -> np.ndarray:
        return np.diag(np.asarray(self.q, dtype=float))

    @property
    def R(self) -> np.ndarray:
        return np.array([[float(self.r)]])


@dataclass(frozen=True)
class EstimatorDesign:
    """rate_noise (3,): process noise per sample on (theta_dot, alpha_dot, beta_dot) [rad/s].
    Adaptive tracking (rdip.feedback.adaptive) when parameter_directions > 0: the filter also
    estimates that many directions of the parameter errors along each transition, from the
    prior +-parameter_level (relative), with parameter_rate_noise (3,) [rad/s] on the rates
    there (the model's error is then mostly in the estimated directions), and the law
    compensates them; parameter_carry: one set of directions for the tour, each transition
    starting from the estimate the one before left; parameter_bound > 0: after each update the
    estimate c is projected onto the ball |c| <= parameter_bound (relative, as the prior; 0:
    no bound), which keeps an error the filter does not model (an unknown delay) from driving
    the compensation far beyond any parameter error it was designed for."""

    rate_noise: tuple[float, float, float] = tuple(float(w) for w in W_RATES)
    parameter_directions: int = 0
    parameter_level: float = 0.05
    parameter_rate_noise: tuple[float, float, float] = tuple(float(w) / 10 for w in W_RATES)
    parameter_carry: bool = False
    parameter_bound: float = 0.0

    @property
    def adaptive(self) -> bool:
        return self.parameter_directions > 0

    def as_dict(self) -> dict[str, Any]:
        """The [estimator] table; the adaptive keys only when adaptive (so the hash of a
        design without them is what it was before they existed)."""
        d: dict[str, Any] = {"rate_noise": list(self.rate_noise)}
        if self.adaptive:
            d["parameter_directions"] = self.parameter_directions
            d["parameter_level"] = self.parameter_level
            d["parameter_rate_noise"] = list(self.parameter_rate_noise)
            d["parameter_carry"] = self.parameter_carry
            if self.parameter_bound:  # only when set: the hashes of designs before it stay
                d["parameter_bound"] = self.parameter_bound
        return d


MARGIN_KEYS = ("theta_margin", "theta_dot_margin", "u_margin")


@dataclass(frozen=True)
class FeedforwardDesign:
    """Margins: the fractions of the catalogue's theta, theta_dot and u limits the feedforward
    leaves free for feedback; `candidate`: the rule that picks the kept solution.
    `transitions`: margins of single transitions, ((number, ((key, value), ...)), ...) sorted,
    each key one of MARGIN_KEYS; the keys given replace the design-wide ones there."""

    theta_margin: float = 0.0
    theta_dot_margin: float = 0.0
    u_margin: float = 0.0
    candidate: str = "energy"
    max_price: float = 1.0  # tube rule: only solutions within (1 + max_price) x the cheapest
    transitions: tuple[tuple[int, tuple[tuple[str, float], ...]], ...] = ()

    def margins(self, number: int) -> tuple[float, float, float]:
        """(theta, theta_dot, u) margins of transition `number` (fractions of its limits)."""
        own = dict(dict(self.transitions).get(number, ()))
        return tuple(float(own.get(k, getattr(self, k))) for k in MARGIN_KEYS)

    @property
    def has_margins(self) -> bool:
        own = [v for _, kv in self.transitions for _, v in kv]
        return max(self.theta_margin, self.theta_dot_margin, self.u_margin, *own) > 0

    def as_dict(self) -> dict[str, Any]:
        """The [feedforward] table; `transitions` only when set (so the hash of a design
        without it is what it was before it existed)."""
        d: dict[str, Any] = {k: getattr(self, k) for k in (*MARGIN_KEYS, "candidate", "max_price")}
        if self.transitions:
            d["transitions"] = {str(n): dict(kv) for n, kv in self.transitions}
        return d


@dataclass(frozen=True)
class Design:
    """Every choice of a tour's design (see the module docstring for the file)."""

    name: str = "paper"
    description: str = ""
    # The paper's choices, owned by rdip.feedback.hold, .tracking and .schedule.
    hold: WeightsDesign = WeightsDesign(tuple(np.diag(Q_HOLD).tolist()), float(R_HOLD[0, 0]))
    tracking: WeightsDesign = WeightsDesign(tuple(np.diag(Q_TRACK).tolist()), float(R_TRACK[0, 0]))
    terminal_scale: float = 1.0
    estimator: EstimatorDesign = field(default_factory=EstimatorDesign)
    feedforward: FeedforwardDesign = field(default_factory=FeedforwardDesign)
    command_limit: float = 1.0
    drive_lag: float = 0.0  # s: the feedforward commands u* + drive_lag du*/dt
    drive_limit: float = 0.0  # rad/s^2: > 0 caps every phase's command limit (0: no cap)
    latency_max: float = 0.0  # s: > 0 estimates an unknown command latency up to this
    coulomb_compensation: float = 0.0  # > 0: the holds estimate joint 2's Coulomb friction
    robust_hold: float = 0.0  # > 0: hold gains stable for every parameter within +-this

    def __post_init__(self) -> None:
        _check(self, "design")

    def as_dict(self) -> dict[str, Any]:
        """The file's content as plain data (what `to_toml_text` writes)."""
        d = asdict(self)
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "description": self.description,
            "hold": {"q": list(d["hold"]["q"]), "r": d["hold"]["r"]}
            | (  # only when set: the hashes of designs before it stay
                {"coulomb_compensation": self.coulomb_compensation}
                if self.coulomb_compensation
                else {}
            )
            | ({"robust_level": self.robust_hold} if self.robust_hold else {}),
            "tracking": {
                "q": list(d["tracking"]["q"]),
                "r": d["tracking"]["r"],
                "terminal_scale": self.terminal_scale,
            },
            "estimator": self.estimator.as_dict(),
            "feedforward": self.feedforward.as_dict(),
            "controller": {"command_limit": self.command_limit}
            | ({"drive_lag": self.drive_lag} if self.drive_lag else {})
            | ({"drive_limit": self.drive_limit} if self.drive_limit else {})
            | ({"latency_max": self.latency_max} if self.latency_max else {}),
        }

    def content_hash(self) -> str:
        """16 hex digits of SHA-256 over every choice (not the name or description)."""
        d = self.as_dict()
        d.pop("name"), d.pop("description")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def renamed(self, name: str, description: str = "") -> Design:
        return replace(self, name=name, description=description)

    def to_toml_text(self, provenance: dict[str, Any] | None = None) -> str:
        d = self.as_dict()
        lines = [
            "# rdip design file: every choice the design of a tour makes (docs/robustness.md).",
            f"# State order of q: {', '.join(STATE_NAMES)}.",
            f"# content hash of these choices: {self.content_hash()}",
            f'format = "{FORMAT}"',
            f"version = {VERSION}",
            f"name = {json.dumps(self.name)}",
            f"description = {json.dumps(self.description)}",
        ]
        for section in ("hold", "tracking", "estimator", "feedforward", "controller"):
            lines += ["", f"[{section}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in d[section].items()]
        if provenance:
            lines += ["", "[provenance]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in provenance.items()]
        return "\n".join(lines) + "\n"

    def to_toml(self, path: str | Path, provenance: dict[str, Any] | None = None) -> None:
        atomic_write_text(Path(path), self.to_toml_text(provenance))

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str) -> Design:
        data = dict(data)
        data.pop("provenance", None)
        _expect_keys(data, TOP_KEYS, source)
        if data.get("format") != FORMAT:
            raise DesignError(
                f"{source}: 'format' must be \"{FORMAT}\", got {data.get('format')!r}"
            )
        if data.get("version") != VERSION:
            raise DesignError(f"{source}: 'version' must be {VERSION}, got {data.get('version')!r}")
        base = cls()
        tables = {}
        for name in ("hold", "tracking", "estimator", "feedforward", "controller"):
            t = data.get(name, {})
            if not isinstance(t, dict):
                raise DesignError(f"{source}: [{name}] must be a table, got {t!r}")
            tables[name] = t
        _expect_keys(
            tables["hold"], ("q", "r", "coulomb_compensation", "robust_level"), f"{source} [hold]"
        )
        _expect_keys(tables["tracking"], ("q", "r", "terminal_scale"), f"{source} [tracking]")
        _expect_keys(
            tables["estimator"],
            (
                "rate_noise",
                "parameter_directions",
                "parameter_level",
                "parameter_rate_noise",
                "parameter_carry",
                "parameter_bound",
            ),
            f"{source} [estimator]",
        )
        _expect_keys(
            tables["feedforward"],
            (*MARGIN_KEYS, "candidate", "max_price", "transitions"),
            f"{source} [feedforward]",
        )
        _expect_keys(
            tables["controller"],
            ("command_limit", "drive_lag", "drive_limit", "latency_max"),
            f"{source} [controller]",
        )
        h, t, e = tables["hold"], tables["tracking"], tables["estimator"]
        ff, ctl = tables["feedforward"], tables["controller"]

        def num(table, key, default, where):
            v = table.get(key, default)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise DesignError(f"[{where}] {key} must be a number, got {v!r}")
            return float(v)

        def flag(table, key, default, where):
            v = table.get(key, default)
            if not isinstance(v, bool):
                raise DesignError(f"[{where}] {key} must be true or false, got {v!r}")
            return v

        def count(table, key, default, where):
            v = table.get(key, default)
            if isinstance(v, bool) or not isinstance(v, int):
                raise DesignError(f"[{where}] {key} must be a whole number, got {v!r}")
            return v

        def vec(table, key, default, n, where):
            v = table.get(key, default)
            if not isinstance(v, list | tuple) or len(v) != n:
                raise DesignError(f"[{where}] {key} must be a list of {n} numbers")
            return tuple(num({key: x}, key, 0, where) for x in v)

        try:
            return cls(
                name=str(data.get("name", Path(source).stem)),
                description=str(data.get("description", "")),
                hold=WeightsDesign(
                    vec(h, "q", base.hold.q, NX, "hold"), num(h, "r", base.hold.r, "hold")
                ),
                tracking=WeightsDesign(
                    vec(t, "q", base.tracking.q, NX, "tracking"),
                    num(t, "r", base.tracking.r, "tracking"),
                ),
                terminal_scale=num(t, "terminal_scale", base.terminal_scale, "tracking"),
                estimator=EstimatorDesign(
                    vec(e, "rate_noise", base.estimator.rate_noise, 3, "estimator"),
                    count(e, "parameter_directions", 0, "estimator"),
                    num(e, "parameter_level", base.estimator.parameter_level, "estimator"),
                    vec(
                        e,
                        "parameter_rate_noise",
                        base.estimator.parameter_rate_noise,
                        3,
                        "estimator",
                    ),
                    flag(e, "parameter_carry", False, "estimator"),
                    num(e, "parameter_bound", 0.0, "estimator"),
                ),
                feedforward=FeedforwardDesign(
                    num(ff, "theta_margin", 0.0, "feedforward"),
                    num(ff, "theta_dot_margin", 0.0, "feedforward"),
                    num(ff, "u_margin", 0.0, "feedforward"),
                    str(ff.get("candidate", "energy")),
                    num(ff, "max_price", 1.0, "feedforward"),
                    _per_transition(ff.get("transitions", {}), num),
                ),
                command_limit=num(ctl, "command_limit", base.command_limit, "controller"),
                drive_lag=num(ctl, "drive_lag", 0.0, "controller"),
                drive_limit=num(ctl, "drive_limit", 0.0, "controller"),
                latency_max=num(ctl, "latency_max", 0.0, "controller"),
                coulomb_compensation=num(h, "coulomb_compensation", 0.0, "hold"),
                robust_hold=num(h, "robust_level", 0.0, "hold"),
            )
        except DesignError as err:
            raise DesignError(f"{source}: {err}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Design:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            raise DesignError(
                f"{path}: no such design file (or a design name: {', '.join(design_names())})"
            ) from None
        except OSError as e:
            raise DesignError(f"{path}: cannot read the design file ({e.strerror})") from None
        except UnicodeDecodeError as e:
            raise DesignError(f"{path}: not valid UTF-8 ({e})") from None
        except tomllib.TOMLDecodeError as e:
            raise DesignError(f"{path}: not valid TOML ({e})") from None
        return cls.from_mapping(data, str(path))


def _check(d: Design, source: str) -> None:
    for where, w in (("hold", d.hold), ("tracking", d.tracking)):
        q = np.asarray(w.q, dtype=float)
        if q.shape != (NX,) or not np.all(np.isfinite(q)) or np.any(q < 0):
            raise DesignError(f"[{where}] q must be {NX} finite numbers >= 0, got {list(w.q)}")
        if not (np.isfinite(w.r) and w.r > 0):
            raise DesignError(f"[{where}] r must be a finite number > 0, got {w.r}")
    if not (np.isfinite(d.terminal_scale) and d.terminal_scale > 0):
        raise DesignError(f"[tracking] terminal_scale must be > 0, got {d.terminal_scale}")
    rn = np.asarray(d.estimator.rate_noise, dtype=float)
    if rn.shape != (3,) or not np.all(np.isfinite(rn)) or np.any(rn <= 0):
        raise DesignError(f"[estimator] rate_noise must be 3 numbers > 0 [rad/s], got {list(rn)}")
    est = d.estimator
    if not (0 <= est.parameter_directions <= MAX_DIRECTIONS):
        raise DesignError(
            f"[estimator] parameter_directions must be 0 (off) .. {MAX_DIRECTIONS}, "
            f"got {est.parameter_directions}"
        )
    if not (0.0 < est.parameter_level <= 0.5):
        raise DesignError(
            f"[estimator] parameter_level must be in (0, 0.5] (relative), got {est.parameter_level}"
        )
    prn = np.asarray(est.parameter_rate_noise, dtype=float)
    if prn.shape != (3,) or not np.all(np.isfinite(prn)) or np.any(prn <= 0):
        raise DesignError(
            f"[estimator] parameter_rate_noise must be 3 numbers > 0 [rad/s], got {list(prn)}"
        )
    if not (0.0 <= est.parameter_bound <= 1.0):
        raise DesignError(
            f"[estimator] parameter_bound must be 0 (no bound) or in (0, 1] (relative), "
            f"got {est.parameter_bound}"
        )
    ff = d.feedforward
    for key in MARGIN_KEYS:
        v = getattr(ff, key)
        if not (0.0 <= v <= MAX_MARGIN):
            raise DesignError(f"[feedforward] {key} must be in [0, {MAX_MARGIN}], got {v}")
    for n, kv in ff.transitions:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise DesignError(f"[feedforward] transitions: {n!r} is not a transition number >= 1")
        for key, v in kv:
            if key not in MARGIN_KEYS:
                raise DesignError(
                    f"[feedforward] transitions.{n}: unknown key {key!r} "
                    f"(expected one of {', '.join(MARGIN_KEYS)})"
                )
            if not (0.0 <= v <= MAX_MARGIN):
                raise DesignError(
                    f"[feedforward] transitions.{n}.{key} must be in [0, {MAX_MARGIN}], got {v}"
                )
    numbers = [n for n, _ in ff.transitions]
    if numbers != sorted(set(numbers)):
        raise DesignError(f"[feedforward] transitions must be sorted and distinct, got {numbers}")
    if not (0.0 <= ff.max_price <= 10.0):
        raise DesignError(f"[feedforward] max_price must be in [0, 10], got {ff.max_price}")
    if ff.candidate not in CANDIDATE_RULES:
        raise DesignError(
            f"[feedforward] candidate must be one of {', '.join(CANDIDATE_RULES)}, "
            f"got {ff.candidate!r}"
        )
    if not (0.0 <= d.drive_lag <= MAX_DRIVE_LAG):
        raise DesignError(
            f"[controller] drive_lag must be in [0, {MAX_DRIVE_LAG}] s, got {d.drive_lag}"
        )
    if not (d.drive_limit == 0.0 or 1.0 <= d.drive_limit <= MAX_DRIVE_LIMIT):
        raise DesignError(
            f"[controller] drive_limit must be 0 (no cap) or in [1, {MAX_DRIVE_LIMIT:g}] "
            f"rad/s^2, got {d.drive_limit}"
        )
    lat = d.latency_max / SAMPLE_PERIOD
    if not (d.latency_max == 0.0 or (1 <= lat <= MAX_LATENCY and abs(lat - round(lat)) < 1e-9)):
        raise DesignError(
            f"[controller] latency_max must be 0 (off) or a whole number of {SAMPLE_PERIOD:g} s "
            f"samples in [{SAMPLE_PERIOD:g}, {MAX_LATENCY * SAMPLE_PERIOD:g}] s, got {d.latency_max}"
        )
    if not (0.0 <= d.coulomb_compensation <= MAX_COULOMB_COMPENSATION):
        raise DesignError(
            f"[hold] coulomb_compensation must be 0 (off) or in (0, {MAX_COULOMB_COMPENSATION:g}], "
            f"got {d.coulomb_compensation}"
        )
    if not (0.0 <= d.robust_hold <= MAX_ROBUST_LEVEL):
        raise DesignError(
            f"[hold] robust_level must be 0 (off) or in (0, {MAX_ROBUST_LEVEL:g}] (relative), "
            f"got {d.robust_hold}"
        )
    if not (1.0 <= d.command_limit <= 10.0):
        raise DesignError(f"[controller] command_limit must be in [1, 10], got {d.command_limit}")


def _per_transition(table, num) -> tuple[tuple[int, tuple[tuple[str, float], ...]], ...]:
    """[feedforward] transitions = {"N" = {theta_margin = ...}, ...} as FeedforwardDesign
    holds it (sorted by number)."""
    if not isinstance(table, dict):
        raise DesignError(
            f"[feedforward] transitions must be a table of transition numbers, e.g. "
            f'{{ "12" = {{ theta_margin = 0.2 }} }}, got {table!r}'
        )
    out = {}
    for key, kv in table.items():
        if not str(key).isdigit() or int(key) < 1:
            raise DesignError(f"[feedforward] transitions: {key!r} is not a transition number >= 1")
        where = f"feedforward] transitions.{key}"
        if not isinstance(kv, dict) or not kv:
            raise DesignError(f"[{where} must be a table of margins, got {kv!r}")
        _expect_keys(kv, MARGIN_KEYS, f"[{where}")
        out[int(key)] = tuple(sorted((k, num(kv, k, 0.0, where)) for k in kv))
    return tuple(sorted(out.items()))


def _expect_keys(table: dict, allowed: tuple[str, ...], source: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise DesignError(
            f"{source}: unknown key {unknown[0]!r} (expected one of {', '.join(allowed)})"
        )


def _toml_value(v) -> str:
    """v as a TOML value: booleans, strings, numbers, lists and (inline) tables of them."""
    if isinstance(v, dict):
        return (
            "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
        )
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    return repr(float(v))


def design_of_summary(summary: dict, source: str) -> Design:
    """The design a run folder's summary.json records; folders written before design files
    existed flew the paper's design."""
    if "design" not in summary:
        return load_design("paper")
    if not isinstance(summary["design"], dict):
        raise DesignError(f"{source}: field 'design' must be a table")
    return Design.from_mapping(summary["design"], f"{source} field 'design'")


def load_design(spec: str | Path | None = None) -> Design:
    """A named design ('paper', 'robust', ...) or a design file; None: the default design."""
    spec = DEFAULT_DESIGN if spec is None else spec
    if isinstance(spec, str) and spec in design_names():
        text = (resources.files("rdip") / "data" / "designs" / f"{spec}.toml").read_text("utf-8")
        return Design.from_mapping(tomllib.loads(text), f"design '{spec}'")
    path = Path(spec)
    if not path.suffix and not path.exists():
        raise DesignError(
            f"unknown design {str(spec)!r} (expected a design file or one of "
            f"{', '.join(design_names())})"
        )
    return Design.from_toml(path)
