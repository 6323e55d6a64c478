"""The rules a trajectory file (`rdip.feedforward.files`) must keep: its format name and the
versions read, its error, and the checks of a loaded file against itself.

A loaded file is checked before anything uses it (a file edited by hand, a sidecar swapped
between transitions, a truncated or bit-flipped entry): every sidecar field the code reads
exists with its type (`check_sidecar`); the transition number is the one in the file name; the
parameter values hash to the recorded hash; the boundary states are the named equilibria (up to
whole turns, `transition_from_record`); the CSV has the rows of T at the sample rate, starts at
x0 and ends at xT, equals the knots' interpolant sampled at the sample rate and keeps the
limits; the energy and the cost are the transcription's quadrature of u^2 on the knots
(`knot_energy`, `objective_weights`). Any failure: TrajectoryFileError naming the file and the
field. `rdip.feedforward.files.parse_trajectory` runs these checks with the tolerances below.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np

from rdip.core.errors import RdipError
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.trajectory import Trajectory

FORMAT = "rdip-trajectory"
READABLE_VERSIONS = (1, 2)  # v1 sidecars have no 'energy': their 'cost' was the energy


class TrajectoryFileError(RdipError):
    """A trajectory file or sidecar is missing, malformed or from other parameters."""


BC_TOL = 1e-8  # the CSV's first / last row against the sidecar's x0 / xT (the solver's bound)
SAMPLE_TOL = 1e-7  # the CSV's rows against the knots' interpolant resampled (written exactly)
LIMIT_SLACK = 1e-4  # a sample may exceed a limit by this fraction (the interpolant between the
#                     verified grid points; the solver keeps a 1e-4 back-off)
COST_RTOL = 1e-8  # the recorded energy / cost against the quadrature recomputed from the knots
MODES = ("fixed-time", "minimum-time")
MAX_ROWS = 10_000_000  # a sidecar asking for more samples than this is not a trajectory file


def _is_num(v) -> bool:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:  # an integer beyond the float range
        return False


def _vec(n: int | None):
    def check(v) -> bool:
        return isinstance(v, list) and (n is None or len(v) == n) and all(map(_is_num, v))

    return check, f"a list of {n} finite numbers" if n is not None else "a list of numbers"


def _mat(n: int, m: int):
    def check(v) -> bool:
        return (
            isinstance(v, list)
            and len(v) == n
            and all(isinstance(r, list) and len(r) == m and all(map(_is_num, r)) for r in v)
        )

    return check, f"a list of {n} rows of {m} finite numbers"


def _or_none(spec):
    check, text = spec
    return (lambda v: v is None or check(v)), f"{text} or null"


NUM = (_is_num, "a finite number")
NONNEG = (lambda v: _is_num(v) and v >= 0, "a finite number >= 0")
POS = (lambda v: _is_num(v) and v > 0, "a finite number > 0")
INT = (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer")
POS_INT = (lambda v: INT[0](v) and v >= 1, "an integer >= 1")
STR = (lambda v: isinstance(v, str), "a string")
BOOL = (lambda v: isinstance(v, bool), "true or false")
OBJ = (lambda v: isinstance(v, dict), "an object")
LIST = (lambda v: isinstance(v, list), "a list")
BOUNDS = (
    lambda v: _vec(2)[0](v) and v[0] < v[1],
    "[lo, hi] with lo < hi",
)
_MISSING = object()


def _short(v) -> str:
    try:
        text = json.dumps(v)
    except (TypeError, ValueError):
        text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _field(doc: dict, dotted: str, spec, side: Path, optional: bool = False):
    """doc[a][b]... for dotted 'a.b...', checked by `spec` (predicate, what it must be)."""
    v = doc
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if not isinstance(v, dict):
            where = ".".join(parts[:i])
            raise TrajectoryFileError(f"{side}: field '{where}' must be an object, got {_short(v)}")
        v = v.get(part, _MISSING)
        if v is _MISSING:
            if optional:
                return None
            raise TrajectoryFileError(f"{side}: field '{'.'.join(parts[: i + 1])}' is missing")
    check, text = spec
    if not check(v):
        raise TrajectoryFileError(f"{side}: field '{dotted}' must be {text}, got {_short(v)}")
    return v


def check_sidecar(meta, side: Path) -> None:
    """Every field the code reads exists with its type (TrajectoryFileError naming it)."""
    from rdip.feedforward.transcription import TRANSCRIPTIONS

    if not isinstance(meta, dict):
        raise TrajectoryFileError(f"{side}: a sidecar is a JSON object, got {_short(meta)}")
    version = meta.get("format_version")
    if meta.get("format") != FORMAT or not INT[0](version) or version not in READABLE_VERSIONS:
        raise TrajectoryFileError(
            f"{side}: not an {FORMAT} sidecar of version {' or '.join(map(str, READABLE_VERSIONS))}"
        )

    def f(dotted, spec, optional=False):
        return _field(meta, dotted, spec, side, optional)

    f("params", OBJ)
    f("params.hash", STR)
    f("params.values", OBJ)
    f("transition", OBJ)
    f("transition.number", POS_INT)
    f("transition.start", STR)
    f("transition.end", STR)
    f("transition.x0", _vec(7))
    f("transition.xT", _vec(7))
    f("transition.T", POS)
    limits = f("transition.limits", OBJ)
    known = {"theta_max", "theta_dot_max", "u_max", "alpha_bounds", "beta_bounds"}
    known |= {"alpha_dot_max", "beta_dot_max"}
    extra = sorted(set(limits) - known)
    if extra:
        raise TrajectoryFileError(f"{side}: field 'transition.limits' has unknown key {extra[0]!r}")
    for name in ("theta_max", "theta_dot_max", "u_max"):
        f(f"transition.limits.{name}", POS)
    for name in ("alpha_bounds", "beta_bounds"):
        f(f"transition.limits.{name}", _or_none(BOUNDS), optional=True)
    for name in ("alpha_dot_max", "beta_dot_max"):
        f(f"transition.limits.{name}", _or_none(POS), optional=True)
    f("mode", (lambda v: v in MODES, f"one of {', '.join(MODES)}"), optional=True)
    f("catalogue_T", POS, optional=True)
    f("cost", NUM)
    if version >= 2:
        f("energy", NONNEG)
    f("objective", OBJ, optional=True)
    f("objective.time_weight", NONNEG, optional=True)
    f("objective.energy_weight", NONNEG, optional=True)
    kind = f(
        "transcription", (lambda v: v in TRANSCRIPTIONS, f"one of {', '.join(TRANSCRIPTIONS)}")
    )
    n = f("n_segments", POS_INT)
    f("sample_rate_hz", POS)
    f("solver", OBJ, optional=True)
    f("solver.solve_time_s", _or_none(NUM), optional=True)
    passed = f("verification.passed", BOOL)
    f("verification.reasons", LIST)
    f("verification.bc_error", NUM)
    f("verification.dynamics_error_angles_rad", NUM)
    f("verification.window_error_rad", NUM if passed else _or_none(NUM))
    use = f("verification.limit_use_percent", OBJ)
    for name in ("theta", "theta_dot", "u"):
        f(f"verification.limit_use_percent.{name}", NUM)
    if not all(map(_is_num, use.values())):
        raise TrajectoryFileError(
            f"{side}: field 'verification.limit_use_percent' must hold finite numbers"
        )
    f("kept", STR)
    attempts = f("attempts", LIST)
    for i, a in enumerate(attempts):
        if not (isinstance(a, dict) and INT[0](a.get("iterations"))):
            raise TrajectoryFileError(
                f"{side}: field 'attempts[{i}]' must be an object with an integer 'iterations'"
            )
    f("pipeline_wall_time_s", NONNEG)
    f("cache_key", STR)
    f("knots", OBJ)
    f("knots.kind", (lambda v: v == kind, f"the transcription {kind!r}"))
    f("knots.t", _vec(n + 1))
    f("knots.x", _mat(n + 1, 7))
    f("knots.u", _vec(n + 1))
    f("knots.u_mid", _vec(n) if kind == "hermite-simpson" else (lambda v: v is None, "null"))


def transition_from_record(rec: dict, side: Path) -> Transition:
    """The Transition a (checked) sidecar records, its boundary states checked against the
    equilibria it names: x0 (xT) is the state of 'start' ('end') up to whole turns of the
    three angles, rates and int_theta zero."""
    from rdip.core.equilibria import equilibrium_by_name, wrap_angle
    from rdip.feedforward.catalogue import Limits

    eps = {}
    for key in ("start", "end"):
        try:
            eps[key] = equilibrium_by_name(rec[key])
        except KeyError:
            raise TrajectoryFileError(
                f"{side}: field 'transition.{key}' = {_short(rec[key])} is no equilibrium"
            ) from None
    if eps["start"].index == eps["end"].index:
        raise TrajectoryFileError(f"{side}: 'transition.start' and '.end' are the same equilibrium")
    states = {}
    for key, name in (("x0", "start"), ("xT", "end")):
        x = np.array(rec[key], dtype=float)
        ref = eps[name].state
        off = max(
            float(np.max(np.abs(wrap_angle(x[:3] - ref[:3])))),
            float(np.max(np.abs(x[3:] - ref[3:]))),
        )
        if not off <= 1e-9:
            raise TrajectoryFileError(
                f"{side}: field 'transition.{key}' is not the state of {eps[name].name}, the "
                f"equilibrium 'transition.{name}' names (off by {off:.3g})"
            )
        states[key] = x
    lim = rec["limits"]
    limits = Limits(
        **{
            k: (tuple(v) if isinstance(v, list) else (None if v is None else float(v)))
            for k, v in lim.items()
        }
    )
    return Transition(
        int(rec["number"]),
        eps["start"],
        eps["end"],
        states["x0"],
        states["xT"],
        float(rec["T"]),
        limits,
    )


@functools.cache
def _energy_function(kind: str, n_points: int):
    """The transcription's quadrature of u^2 as a CasADi Function (U (1, P), h) -> energy: the
    expression the solver's objective evaluates (the same symbolic path, MX slicing)."""
    import casadi as ca

    from rdip.feedforward.transcription import get_transcription

    U, h = ca.MX.sym("U", 1, n_points), ca.MX.sym("h")
    return ca.Function("energy", [U, h], [get_transcription(kind)._energy_quadrature(U, h)])


def knot_energy(knots: Trajectory) -> float:
    """Integral of u^2 dt on the knots by the transcription's own quadrature (trapezoid rule;
    Simpson with the midpoint inputs), as the solver's objective computed it."""
    if knots.kind == "hermite-simpson":
        U = np.empty(2 * knots.n_segments + 1)
        U[0::2], U[1::2] = knots.u, knots.u_mid
    else:
        U = knots.u
    h = knots.T / knots.n_segments
    return float(_energy_function(knots.kind, U.size)(U[None, :], h))


def objective_weights(meta: dict) -> tuple[float, float]:
    """(time weight, energy weight) of the recorded cost: cost = w_T T + w_E energy."""
    from rdip.feedforward.problem import MIN_TIME_ENERGY_WEIGHT

    if meta["format_version"] == 1:
        return 0.0, 1.0  # v1's cost was the energy
    obj = meta.get("objective") or {}
    if meta.get("mode") == "minimum-time":
        default = (1.0, MIN_TIME_ENERGY_WEIGHT)
    else:
        default = (0.0, 1.0)
    return float(obj.get("time_weight", default[0])), float(obj.get("energy_weight", default[1]))
