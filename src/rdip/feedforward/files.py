"""Trajectory files: the interchange format of a solved transition.

`DIR/transition_KK.csv`: header exactly `t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,int_theta,u`,
SI units, one row per sample of a uniform grid (default 1 kHz) from t = 0 to t = T, numbers
written with 17 significant digits (exact double round trip).

`DIR/transition_KK.json`: the sidecar with provenance: parameter hash and values, the transition,
transcription, N, solver and version, iterations, solve time, cost, verification figures, the
pipeline's attempts and why it kept this solution, and the collocation knots (so the
transcription-consistent interpolant can be rebuilt). Loading checks the CSV header and the
provenance against what the caller expects, and the two files against each other (every sidecar
field the code reads, with its type; the transition number of the file name; boundary states,
rows, sample rate, the knots' interpolant, limits, energy and cost: see "reading" below), and
refuses any mismatch with one line naming the file and the field (TrajectoryFileError).
The solve cache (`rdip.feedforward.cache`) stores entries in this same format.
"""

from __future__ import annotations

import functools
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from rdip import __version__
from rdip.core.errors import RdipError
from rdip.core.fileio import atomic_write_text
from rdip.core.params import Params
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.trajectory import Trajectory

HEADER = "t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,int_theta,u"
FORMAT = "rdip-trajectory"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)  # v1 sidecars have no 'energy': their 'cost' was the energy


class TrajectoryFileError(RdipError):
    """A trajectory file or sidecar is missing, malformed or from other parameters."""


@dataclass(frozen=True)
class StoredTrajectory:
    """A solved transition as written to / read from disk. `knots`: the collocation solution
    with its own interpolant; `sampled`: the CSV's uniform samples; `meta`: the sidecar;
    `transition` the transition the sidecar records (its T the solved duration)."""

    number: int
    knots: Trajectory
    sampled: Trajectory
    meta: dict
    transition: Transition | None = None

    @property
    def cost(self) -> float:
        """The objective the solve minimised (see the sidecar's `cost_definition`)."""
        return float(self.meta["cost"])

    @property
    def energy(self) -> float:
        """Integral of u^2 dt of the trajectory [rad^2/s^3]."""
        return float(self.meta["energy"])


def csv_name(number: int) -> str:
    return f"transition_{number:02d}.csv"


def sidecar_name(number: int) -> str:
    return f"transition_{number:02d}.json"


def transition_record(tr: Transition) -> dict:
    return tr.as_dict()


def ipopt_version() -> str:
    """The version of the IPOPT library bundled with CasADi (from its file name)."""
    import re

    for lib in sorted(Path(casadi.__file__).parent.glob("libipopt*")):
        m = re.search(r"\.(\d+\.\d+\.\d+)", lib.name)
        if m:
            return m.group(1)
    return "unknown"


def build_sidecar(result, settings: dict, key: str) -> dict:
    """Sidecar dict of a `FeedforwardResult`."""
    sol = result.solution
    knots = result.trajectory
    p = result.problem.params
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "rdip_version": __version__,
        "columns": HEADER.split(","),
        "units": ["s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s", "rad s", "rad/s^2"],
        "params": {"hash": p.content_hash(), "values": p.as_dict()},
        "transition": transition_record(result.problem.transition.with_(T=sol.T)),
        "mode": "minimum-time" if result.problem.free_time else "fixed-time",
        "catalogue_T": result.problem.transition.T,
        "transcription": sol.transcription,
        "n_segments": sol.n_segments,
        "solver": {
            "name": "ipopt",
            "version": ipopt_version(),
            "linear_solver": "mumps",
            "via": f"casadi {casadi.__version__}",
            "status": sol.status,
            "iterations": sol.iterations,
            "solve_time_s": sol.solve_time,
        },
        "pipeline_wall_time_s": result.wall_time,
        "cost": sol.cost,
        "cost_definition": (
            f"T + {result.problem.energy_weight:g} * integral of u^2 dt [s]"
            if result.problem.free_time
            else "integral of u^2 dt [rad^2/s^3]"
        ),
        "energy": sol.energy,
        "objective": {
            "time_weight": result.problem.time_weight,
            "energy_weight": result.problem.energy_weight,
        },
        "sample_rate_hz": settings["sample_rate"],
        "verification": result.verification.as_dict(),
        "kept": result.kept,
        "attempts": [a.as_dict() for a in result.attempts],
        "settings": settings,
        "cache_key": key,
        "knots": {
            "kind": knots.kind,
            "t": knots.t.tolist(),
            "x": knots.x.tolist(),
            "u": knots.u.tolist(),
            "u_mid": None if knots.u_mid is None else knots.u_mid.tolist(),
        },
    }


def write_trajectory(directory: Path, number: int, sampled: Trajectory, sidecar: dict) -> None:
    """Write the CSV and its sidecar atomically."""
    directory = Path(directory)
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.column_stack([sampled.t, sampled.x, sampled.u]),
        fmt="%.17g",
        delimiter=",",
        header=HEADER,
        comments="",
    )
    atomic_write_text(directory / csv_name(number), buf.getvalue())
    atomic_write_text(directory / sidecar_name(number), json.dumps(sidecar, indent=1) + "\n")


# ---- reading: structure and self-consistency -------------------------------------------------
#
# A loaded file is checked against itself before anything uses it (a file edited by hand, a
# sidecar swapped between transitions, a truncated or bit-flipped entry): every sidecar field the
# code reads exists with its type; the transition number is the one in the file name; the
# parameter values hash to the recorded hash; the boundary states are the named equilibria (up to
# whole turns); the CSV has the rows of T at the sample rate, starts at x0 and ends at xT, equals
# the knots' interpolant sampled at the sample rate and keeps the limits; the energy and the cost
# are the transcription's quadrature of u^2 on the knots. Any failure: TrajectoryFileError naming
# the file and the field.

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


def _parse_numeric_csv(text: str, path: Path, error: type[Exception]):
    import warnings

    fh = io.StringIO(text)
    header = fh.readline().strip()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": the shape check says so
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except ValueError as e:
        raise error(
            f"{path}: not a numeric CSV ({str(e).splitlines()[0] if str(e) else e!r})"
        ) from None
    return header, data


def read_numeric_csv(path: Path, error: type[Exception], missing: str = "missing"):
    """(header line, data (rows, cols)) of a CSV with one header line and numbers below;
    `error(message)` is raised, naming the file, when it is absent or not numeric."""
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: {missing}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    return _parse_numeric_csv(text, Path(path), error)


def read_trajectory(
    csv_path: Path, params: Params | None = None, transition: Transition | None = None
) -> StoredTrajectory:
    """Load a trajectory CSV and its sidecar, checked for structure and self-consistency (see
    above). With `params` / `transition` given, refuse a file solved for other parameters or
    another transition."""
    csv_path = Path(csv_path)
    side = csv_path.with_suffix(".json")
    try:
        csv_bytes = csv_path.read_bytes()
    except FileNotFoundError:
        raise TrajectoryFileError(f"{csv_path}: no such trajectory file") from None
    try:
        side_bytes = side.read_bytes()
    except FileNotFoundError:
        raise TrajectoryFileError(f"{csv_path}: its sidecar {side.name} is missing") from None
    return parse_trajectory(csv_bytes, side_bytes, csv_path, params, transition)


def parse_trajectory(
    csv_bytes: bytes,
    side_bytes: bytes,
    csv_path: Path,
    params: Params | None = None,
    transition: Transition | None = None,
) -> StoredTrajectory:
    """`read_trajectory` of contents already read (the cache checks the bytes it parses against
    its checksums). `csv_path` names the CSV (its sidecar: the same name with .json)."""
    import re

    from rdip.feedforward.problem import TransitionProblem
    from rdip.feedforward.verify import limit_use

    csv_path = Path(csv_path)
    side = csv_path.with_suffix(".json")
    try:
        text = csv_bytes.decode("utf-8")
    except UnicodeDecodeError as e:
        raise TrajectoryFileError(
            f"{csv_path}: not UTF-8 text ({e.reason} at byte {e.start})"
        ) from None
    header, data = _parse_numeric_csv(text, csv_path, TrajectoryFileError)
    if header != HEADER:
        raise TrajectoryFileError(
            f"{csv_path}: header must be exactly '{HEADER}', got '{_short(header)[1:-1]}'"
        )
    if data.shape[1] != 9 or data.shape[0] < 2:
        raise TrajectoryFileError(f"{csv_path}: expected at least 2 rows of 9 columns")
    if not np.all(np.isfinite(data)):
        raise TrajectoryFileError(f"{csv_path}: contains NaN or inf")
    if data[0, 0] != 0.0 or not np.all(np.diff(data[:, 0]) > 0):
        raise TrajectoryFileError(f"{csv_path}: column t must start at 0 and increase")
    try:
        meta = json.loads(side_bytes.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise TrajectoryFileError(
            f"{side}: not UTF-8 text ({e.reason} at byte {e.start})"
        ) from None
    except (ValueError, RecursionError) as e:
        raise TrajectoryFileError(f"{side}: not valid JSON ({e})") from None
    check_sidecar(meta, side)
    if meta["format_version"] == 1:
        meta["energy"] = meta["cost"]
    rec = meta["transition"]
    number = rec["number"]
    named = re.fullmatch(r"transition_(\d+)\.csv", csv_path.name)
    if named and int(named[1]) != number:
        raise TrajectoryFileError(
            f"{side}: is the sidecar of transition {number} ({rec['start']} -> {rec['end']}), "
            f"not of transition {int(named[1])} as its name says"
        )
    p = Params.from_mapping(meta["params"]["values"], source=f"{side}: params.values")
    if p.content_hash() != meta["params"]["hash"]:
        raise TrajectoryFileError(
            f"{side}: field 'params.values' hashes to {p.content_hash()}, not to the recorded "
            f"'params.hash' {meta['params']['hash']}"
        )
    if params is not None and meta["params"]["hash"] != params.content_hash():
        raise TrajectoryFileError(
            f"{csv_path}: solved for parameters {meta['params']['hash']}, but the active "
            f"parameters are {params.content_hash()}; solve again for these parameters"
        )
    if transition is not None and rec != transition_record(transition):
        raise TrajectoryFileError(
            f"{csv_path}: solved for another transition spec than transition "
            f"{transition.number} of the active catalogue; solve again"
        )
    tr = transition_from_record(rec, side)
    T = tr.T
    if abs(data[-1, 0] - T) > 1e-9:
        raise TrajectoryFileError(f"{csv_path}: last row t = {data[-1, 0]} but T = {T}")
    kn = meta["knots"]
    t_kn = np.array(kn["t"], dtype=float)
    h = T / (t_kn.size - 1)
    if not (abs(t_kn[0]) <= 1e-12 and np.max(np.abs(np.diff(t_kn) - h)) <= 1e-9 * max(1.0, T)):
        raise TrajectoryFileError(
            f"{side}: field 'knots.t' is not the uniform mesh 0 .. T = {T} s of "
            f"{t_kn.size - 1} segments"
        )
    rate = float(meta["sample_rate_hz"])
    if not T * rate < MAX_ROWS:
        raise TrajectoryFileError(
            f"{side}: field 'sample_rate_hz' = {rate:g} Hz is not a sample rate"
        )
    rows = int(np.floor(T * rate + 1e-9)) + 1  # as Trajectory.sample lays out the grid
    rows += int(T - (rows - 1) / rate > 1e-12)
    if rows != data.shape[0]:
        raise TrajectoryFileError(
            f"{csv_path}: {data.shape[0]} rows, but T = {T:g} s at the sidecar's "
            f"{rate:g} Hz ({side.name}: sample_rate_hz) makes {rows}"
        )
    with np.errstate(all="ignore"):
        knots = Trajectory.from_knots(kn["kind"], t_kn, kn["x"], kn["u"], p, kn["u_mid"])
        sampled = Trajectory.from_knots("sampled", data[:, 0], data[:, 1:8], data[:, 8], p)
        for row, key, x in ((0, "x0", tr.x0), (-1, "xT", tr.xT)):
            off = float(np.max(np.abs(data[row, 1:8] - x)))
            if not off <= BC_TOL:
                where = "first" if row == 0 else "last"
                raise TrajectoryFileError(
                    f"{csv_path}: the {where} row is not the sidecar's transition.{key} (off by "
                    f"{off:.3g} > {BC_TOL:g})"
                )
        expect = knots.sample(rate, p)
        off_t = float(np.max(np.abs(expect.t - sampled.t)))
        off = max(
            float(np.max(np.abs(expect.x - sampled.x))), float(np.max(np.abs(expect.u - sampled.u)))
        )
        if not (off_t <= 1e-9 and off <= SAMPLE_TOL):
            raise TrajectoryFileError(
                f"{csv_path}: its rows are not the knots of {side.name} sampled at {rate:g} Hz "
                f"(off by {max(off, off_t):.3g} > {SAMPLE_TOL:g}); one of the two was changed"
            )
        use = limit_use(sampled, TransitionProblem(tr, p), per_segment=1)
        over = {k: v for k, v in use.items() if not v <= 100 * (1 + LIMIT_SLACK)}
        if over:
            name, v = next(iter(over.items()))
            raise TrajectoryFileError(
                f"{csv_path}: {name} reaches {v:.4g} % of its limit in {side.name} "
                "(transition.limits); a verified trajectory keeps its limits"
            )
        energy = knot_energy(knots)
    if not abs(energy - meta["energy"]) <= COST_RTOL * max(1.0, abs(energy)):
        raise TrajectoryFileError(
            f"{side}: field 'energy' = {meta['energy']:.10g} is not the integral of u^2 dt of its "
            f"knots ({energy:.10g})"
        )
    w_t, w_e = objective_weights(meta)
    cost = w_t * T + w_e * energy
    if not abs(cost - meta["cost"]) <= COST_RTOL * max(1.0, abs(cost)):
        raise TrajectoryFileError(
            f"{side}: field 'cost' = {meta['cost']:.10g} is not {w_t:g} T + {w_e:g} * integral "
            f"of u^2 dt of its knots ({cost:.10g})"
        )
    return StoredTrajectory(number, knots, sampled, meta, tr)
