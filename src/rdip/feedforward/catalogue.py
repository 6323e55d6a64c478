"""The transition catalogue: boundary states, durations and limits of each transition.

The paper's 12 transitions ship as `rdip/data/transitions.toml` (its header documents the schema);
a user's own catalogue file with the same schema loads the same way. The file order is the flight
order (for the paper: an Eulerian circuit of the equilibrium graph).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from rdip.core.equilibria import Equilibrium, equilibria, equilibrium_by_name, wrap_angle
from rdip.core.errors import CatalogueError

SCHEMA_VERSION = 1

# Physically meaningful bounds of a catalogue entry (a value outside is a CatalogueError naming the
# transition, the field and the range). A swing-up takes seconds: T up to a minute. Full turns
# added to a boundary angle: at most 10 either way. The arm within 10 turns, and so the angle
# bounds within 11 turns of 0. Rates up to 1000 rad/s (about 10,000 rpm, beyond any arm motor
# under load); the arm's acceleration up to 1e4 rad/s^2 (1000 g at a 0.1 m pivot radius).
MAX_NUMBER = 999  # transition numbers 1..999
T_MAX = 60.0  # s
MAX_TURNS = 10
THETA_MAX = 2 * math.pi * MAX_TURNS  # rad
ANGLE_BOUND = 2 * math.pi * (MAX_TURNS + 1)  # rad
RATE_MAX = 1000.0  # rad/s
U_MAX = 1e4  # rad/s^2
_REQUIRED = ("number", "start", "end", "T", "theta_max", "theta_dot_max", "u_max")
_OPTIONAL = (
    "start_turns",
    "end_turns",
    "alpha_bounds",
    "beta_bounds",
    "alpha_dot_max",
    "beta_dot_max",
)


@dataclass(frozen=True)
class Limits:
    """Path limits [rad, rad/s, rad/s^2]; the optional ones are None when not set."""

    theta_max: float
    theta_dot_max: float
    u_max: float
    alpha_bounds: tuple[float, float] | None = None
    beta_bounds: tuple[float, float] | None = None
    alpha_dot_max: float | None = None
    beta_dot_max: float | None = None

    def scaled(self, factor: float) -> Limits:
        """All limits widened (factor > 1) or tightened about their centre by `factor`."""

        def box(b):
            if b is None:
                return None
            mid, half = (b[0] + b[1]) / 2, (b[1] - b[0]) / 2
            return (mid - factor * half, mid + factor * half)

        def opt(v):
            return None if v is None else v * factor

        return Limits(
            self.theta_max * factor,
            self.theta_dot_max * factor,
            self.u_max * factor,
            box(self.alpha_bounds),
            box(self.beta_bounds),
            opt(self.alpha_dot_max),
            opt(self.beta_dot_max),
        )

    def as_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, eq=False)
class Transition:
    """One transition. x0, xT: boundary states (7,) with unwrapped angles; T [s]."""

    number: int
    start: Equilibrium
    end: Equilibrium
    x0: np.ndarray
    xT: np.ndarray
    T: float
    limits: Limits

    @property
    def label(self) -> str:
        return f"{self.number}: {self.start.name} -> {self.end.name}"

    def with_(self, **changes) -> Transition:
        """A copy with T or limits changed (used by continuation and tests)."""
        fields = {**self.__dict__, **changes}
        return Transition(**fields)

    def as_dict(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "start": self.start.name,
            "end": self.end.name,
            "x0": self.x0.tolist(),
            "xT": self.xT.tolist(),
            "T": self.T,
            "limits": self.limits.as_dict(),
        }


@dataclass(frozen=True)
class Catalogue:
    """The transitions in flight order."""

    name: str
    transitions: tuple[Transition, ...]
    source: str

    def __iter__(self):
        return iter(self.transitions)

    def __len__(self) -> int:
        return len(self.transitions)

    def get(self, number: int) -> Transition:
        for tr in self.transitions:
            if tr.number == number:
                return tr
        raise CatalogueError(
            f"{self.source}: no transition {number} (numbers: "
            f"{', '.join(str(t.number) for t in self.transitions)})"
        )

    def showcase(self) -> Transition:
        """The transition the single-transition figures show: the swing-up from every link
        down to every link up when the catalogue has it (the paper's transition 11), else
        the first transition."""
        for tr in self.transitions:
            if not any(tr.start.ups) and all(tr.end.ups):
                return tr
        return self.transitions[0]

    def chain_problems(self) -> list[str]:
        """Where the flight order breaks: a transition not starting where the previous ended
        (modulo 2 pi), or a tour not returning to its start. Empty when it chains."""
        problems = []
        trs = self.transitions
        for prev, nxt in zip(trs, trs[1:] + trs[:1], strict=True):
            if nxt.start.index != prev.end.index:
                problems.append(
                    f"transition {nxt.number} starts at {nxt.start.name} but "
                    f"transition {prev.number} ends at {prev.end.name}"
                )
        return problems

    def is_eulerian_circuit(self) -> bool:
        """True when the transitions chain into a closed tour using each directed edge between
        distinct equilibria exactly once (12 edges for 4 equilibria)."""
        if self.chain_problems() or not self.transitions:
            return False
        n_eq = len(equilibria(2))
        edges = [(t.start.index, t.end.index) for t in self.transitions]
        return len(set(edges)) == len(edges) == n_eq * (n_eq - 1)


def load_catalogue(path: str | Path | None = None) -> Catalogue:
    """Load a catalogue file, or the paper's when `path` is None. Raises CatalogueError."""
    if path is None:
        text = resources.files("rdip").joinpath("data/transitions.toml").read_text()
        return parse_catalogue(tomllib.loads(text), "built-in catalogue")
    from rdip.core.fileio import read_toml

    return parse_catalogue(read_toml(path, CatalogueError, "catalogue file"), str(path))


def parse_catalogue(data: dict[str, Any], source: str) -> Catalogue:
    unknown = sorted(set(data) - {"schema", "name", "transition"})
    if unknown:
        raise CatalogueError(f"{source}: unknown top-level key {_show(unknown[0])}")
    if isinstance(data.get("schema"), bool) or data.get("schema") != SCHEMA_VERSION:
        raise CatalogueError(
            f"{source}: 'schema' must be {SCHEMA_VERSION}, got {_show(data.get('schema'))}"
        )
    if not isinstance(data.get("name", ""), str):
        raise CatalogueError(f"{source}: 'name' must be a string, got {_show(data['name'])}")
    entries = data.get("transition")
    if not isinstance(entries, list) or not entries:
        raise CatalogueError(f"{source}: expected at least one [[transition]] table")
    transitions = tuple(_parse_transition(e, i, source) for i, e in enumerate(entries))
    numbers = [t.number for t in transitions]
    dup = sorted({n for n in numbers if numbers.count(n) > 1})
    if dup:
        raise CatalogueError(f"{source}: transition number {dup[0]} appears more than once")
    return Catalogue(str(data.get("name", source)), transitions, source)


def _parse_transition(entry: Any, i: int, source: str) -> Transition:
    where = f"{source}: transition #{i + 1}"
    if not isinstance(entry, dict):
        raise CatalogueError(f"{where}: expected a table")
    number = entry.get("number")
    if isinstance(number, int) and not isinstance(number, bool) and 1 <= number <= MAX_NUMBER:
        where = f"{source}: transition {number}"
    unknown = sorted(set(entry) - set(_REQUIRED) - set(_OPTIONAL))
    if unknown:
        raise CatalogueError(f"{where}: unknown key {_show(unknown[0])}")
    missing = [k for k in _REQUIRED if k not in entry]
    if missing:
        raise CatalogueError(f"{where}: missing key '{missing[0]}'")
    if isinstance(number, bool) or not isinstance(number, int) or not 1 <= number <= MAX_NUMBER:
        raise CatalogueError(
            f"{where}: 'number' must be an integer in [1, {MAX_NUMBER}], got {_show(number)}"
        )
    eps = {}
    for key in ("start", "end"):
        try:
            eps[key] = equilibrium_by_name(str(entry[key]))
        except KeyError as e:
            raise CatalogueError(f"{where}: '{key}': {e.args[0]}") from None
    if eps["start"].index == eps["end"].index:
        raise CatalogueError(
            f"{where}: 'start' and 'end' are the same equilibrium {eps['end'].name}"
        )
    states = {}
    for key in ("start", "end"):
        turns = entry.get(f"{key}_turns", [0, 0, 0])
        if (
            not isinstance(turns, list)
            or len(turns) != 3
            or any(isinstance(v, bool) or not isinstance(v, int) for v in turns)
        ):
            raise CatalogueError(
                f"{where}: '{key}_turns' must be three integers, got {_show(turns)}"
            )
        if any(abs(v) > MAX_TURNS for v in turns):
            raise CatalogueError(
                f"{where}: '{key}_turns' = {_show(turns)}: each must be a whole number of turns in "
                f"[-{MAX_TURNS}, {MAX_TURNS}]"
            )
        x = eps[key].state.copy()
        x[:3] += 2 * np.pi * np.array(turns, dtype=float)
        states[key] = x
    T = _positive(entry, "T", where, "s", T_MAX)
    limits = Limits(
        theta_max=_positive(entry, "theta_max", where, "rad", THETA_MAX),
        theta_dot_max=_positive(entry, "theta_dot_max", where, "rad/s", RATE_MAX),
        u_max=_positive(entry, "u_max", where, "rad/s^2", U_MAX),
        alpha_bounds=_bounds(entry, "alpha_bounds", where),
        beta_bounds=_bounds(entry, "beta_bounds", where),
        alpha_dot_max=_positive(entry, "alpha_dot_max", where, "rad/s", RATE_MAX, optional=True),
        beta_dot_max=_positive(entry, "beta_dot_max", where, "rad/s", RATE_MAX, optional=True),
    )
    for key, x in states.items():
        if abs(x[0]) > limits.theta_max:
            raise CatalogueError(f"{where}: {key} theta = {x[0]:.4g} rad is outside theta_max")
        for name, idx, b in (("alpha", 1, limits.alpha_bounds), ("beta", 2, limits.beta_bounds)):
            if b is not None and not b[0] <= x[idx] <= b[1]:
                raise CatalogueError(
                    f"{where}: {key} {name} = {x[idx]:.4g} rad is outside {name}_bounds {list(b)}"
                )
    # Sanity: the unwrapped boundary states are still the named equilibria.
    assert np.allclose(wrap_angle(states["end"][1:3] - eps["end"].state[1:3]), 0)
    return Transition(number, eps["start"], eps["end"], states["start"], states["end"], T, limits)


def _positive(entry: dict, key: str, where: str, unit: str, hi: float, optional: bool = False):
    """entry[key] as a float in (0, hi] [unit]."""
    if key not in entry:
        if optional:
            return None
        raise CatalogueError(f"{where}: missing key '{key}'")
    v = entry[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not (_finite(v) and 0 < v <= hi):
        raise CatalogueError(
            f"{where}: '{key}' must be a positive number in (0, {hi:g}] {unit}, got {_show(v)}"
        )
    return float(v)


def _show(v: Any, n: int = 40) -> str:
    """repr(v) for a one-line message, clipped to n characters."""
    text = repr(v)
    return text if len(text) <= n else text[: n - 3] + "..."


def _finite(v: int | float) -> bool:
    """True for a finite float or an int within the float range (TOML integers are unbounded)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _bounds(entry: dict, key: str, where: str):
    if key not in entry:
        return None
    b = entry[key]
    if (
        not isinstance(b, list)
        or len(b) != 2
        or any(isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v) for v in b)
        or b[0] >= b[1]
    ):
        raise CatalogueError(
            f"{where}: '{key}' must be [lo, hi] in rad with lo < hi, got {_show(b)}"
        )
    if max(abs(b[0]), abs(b[1])) > ANGLE_BOUND:
        raise CatalogueError(
            f"{where}: '{key}' = {_show(b)}: lo and hi must be within [-{ANGLE_BOUND:.2f}, "
            f"{ANGLE_BOUND:.2f}] rad ({MAX_TURNS + 1} turns)"
        )
    return (float(b[0]), float(b[1]))
