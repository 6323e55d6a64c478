"""Trajectory files: the interchange format of a solved transition.

`DIR/transition_KK.csv`: header exactly `t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,int_theta,u`,
SI units, one row per sample of a uniform grid (default 1 kHz) from t = 0 to t = T, numbers
written with 17 significant digits (exact double round trip).

`DIR/transition_KK.json`: the sidecar with provenance: parameter hash and values, the transition,
transcription, N, solver and version, iterations, solve time, cost, verification figures, the
pipeline's attempts and why it kept this solution, and the collocation knots (so the
transcription-consistent interpolant can be rebuilt). Loading checks the CSV header and the
provenance against what the caller expects and refuses a mismatch with a clear message.
The solve cache (`rdip.feedforward.cache`) stores entries in this same format.
"""

from __future__ import annotations

import io
import json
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
    with its own interpolant; `sampled`: the CSV's uniform samples; `meta`: the sidecar."""

    number: int
    knots: Trajectory
    sampled: Trajectory
    meta: dict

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


def read_numeric_csv(path: Path, error: type[Exception], missing: str = "missing"):
    """(header line, data (rows, cols)) of a CSV with one header line and numbers below;
    `error(message)` is raised, naming the file, when it is absent or not numeric."""
    try:
        with open(path) as fh:
            header = fh.readline().strip()
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
    except FileNotFoundError:
        raise error(f"{path}: {missing}") from None
    except ValueError as e:
        raise error(f"{path}: not a numeric CSV ({e})") from None
    return header, data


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


def read_trajectory(
    csv_path: Path, params: Params | None = None, transition: Transition | None = None
) -> StoredTrajectory:
    """Load a trajectory CSV and its sidecar. With `params` / `transition` given, refuse a file
    solved for other parameters or another transition."""
    csv_path = Path(csv_path)
    side = csv_path.with_suffix(".json")
    header, data = read_numeric_csv(csv_path, TrajectoryFileError, "no such trajectory file")
    if header != HEADER:
        raise TrajectoryFileError(f"{csv_path}: header must be exactly '{HEADER}', got '{header}'")
    if data.shape[1] != 9 or data.shape[0] < 2:
        raise TrajectoryFileError(f"{csv_path}: expected at least 2 rows of 9 columns")
    if not np.all(np.isfinite(data)):
        raise TrajectoryFileError(f"{csv_path}: contains NaN or inf")
    if data[0, 0] != 0.0 or not np.all(np.diff(data[:, 0]) > 0):
        raise TrajectoryFileError(f"{csv_path}: column t must start at 0 and increase")
    try:
        meta = json.loads(side.read_text())
    except FileNotFoundError:
        raise TrajectoryFileError(f"{csv_path}: its sidecar {side.name} is missing") from None
    except json.JSONDecodeError as e:
        raise TrajectoryFileError(f"{side}: not valid JSON ({e})") from None
    if meta.get("format") != FORMAT or meta.get("format_version") not in READABLE_VERSIONS:
        raise TrajectoryFileError(
            f"{side}: not an {FORMAT} sidecar of version {' or '.join(map(str, READABLE_VERSIONS))}"
        )
    if meta["format_version"] == 1:
        meta["energy"] = meta["cost"]
    if params is not None and meta["params"]["hash"] != params.content_hash():
        raise TrajectoryFileError(
            f"{csv_path}: solved for parameters {meta['params']['hash']}, but the active "
            f"parameters are {params.content_hash()}; solve again for these parameters"
        )
    if transition is not None and meta["transition"] != transition_record(transition):
        raise TrajectoryFileError(
            f"{csv_path}: solved for another transition spec than transition "
            f"{transition.number} of the active catalogue; solve again"
        )
    if abs(data[-1, 0] - meta["transition"]["T"]) > 1e-9:
        raise TrajectoryFileError(
            f"{csv_path}: last row t = {data[-1, 0]} but T = {meta['transition']['T']}"
        )
    p = Params.from_mapping(meta["params"]["values"], source=str(side))
    kn = meta["knots"]
    knots = Trajectory.from_knots(kn["kind"], kn["t"], kn["x"], kn["u"], p, kn["u_mid"])
    sampled = Trajectory.from_knots("sampled", data[:, 0], data[:, 1:8], data[:, 8], p)
    return StoredTrajectory(int(meta["transition"]["number"]), knots, sampled, meta)
