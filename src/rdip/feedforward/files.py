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
rows, sample rate, the knots' interpolant, limits, energy and cost, by the checks of
`rdip.feedforward.file_checks`), and refuses any mismatch with one line naming the file and
the field (TrajectoryFileError).
The solve cache (`rdip.feedforward.cache`) stores entries in this same format.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from rdip._version import __version__
from rdip.core.fileio import atomic_write_text
from rdip.core.params import Params
from rdip.feedforward.catalogue import Transition
from rdip.feedforward.file_checks import (
    BC_TOL,
    COST_RTOL,
    FORMAT,
    LIMIT_SLACK,
    MAX_ROWS,
    READABLE_VERSIONS,
    SAMPLE_TOL,
    TrajectoryFileError,
    _short,
    check_sidecar,
    knot_energy,
    objective_weights,
    transition_from_record,
)
from rdip.feedforward.trajectory import Trajectory

__all__ = [
    "FORMAT",
    "HEADER",
    "READABLE_VERSIONS",
    "StoredTrajectory",
    "TrajectoryFileError",
    "read_trajectory",
    "write_trajectory",
]

HEADER = "t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,int_theta,u"
FORMAT_VERSION = 2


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


def csv_bytes(sampled: Trajectory) -> bytes:
    """The trajectory file's CSV of uniform samples `sampled` (UTF-8)."""
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.column_stack([sampled.t, sampled.x, sampled.u]),
        fmt="%.17g",
        delimiter=",",
        header=HEADER,
        comments="",
    )
    return buf.getvalue().encode("utf-8")


def write_trajectory(directory: Path, number: int, sampled: Trajectory, sidecar: dict) -> None:
    """Write the CSV and its sidecar atomically."""
    directory = Path(directory)
    atomic_write_text(directory / csv_name(number), csv_bytes(sampled).decode("utf-8"))
    atomic_write_text(directory / sidecar_name(number), json.dumps(sidecar, indent=1) + "\n")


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
    from rdip.core.fileio import DATA_LIMIT, read_input

    if not Path(path).exists() and not Path(path).is_symlink():
        raise error(f"{path}: {missing}")
    raw = read_input(path, error, "CSV file", DATA_LIMIT)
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
    from rdip.core.fileio import DATA_LIMIT, read_input

    csv_path = Path(csv_path)
    side = csv_path.with_suffix(".json")
    if not side.exists() and not side.is_symlink() and csv_path.exists():
        raise TrajectoryFileError(f"{csv_path}: its sidecar {side.name} is missing")
    csv_bytes = read_input(csv_path, TrajectoryFileError, "trajectory file", DATA_LIMIT)
    side_bytes = read_input(side, TrajectoryFileError, "trajectory sidecar", DATA_LIMIT)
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
