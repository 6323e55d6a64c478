"""The run folder of `rdip run --out DIR`: the one module that knows its layout.

  transition_KK.csv / .json              feedforward (format: rdip.feedforward.files)
  transition_KK_gains.csv / .json        discrete 1 kHz TVLQR gains the controller runs
                                         (header t,K1..K7; u = u* - K (x - x*))
  transition_KK_gains_continuous.csv     continuous DRE gains at the same times (comparison)
  holds.json                             the hold LQR of every equilibrium: K_d (discrete, what
                                         the controller runs in a hold), K_c, Q, R, dt
  design.toml                            the design the run flew (rdip.design; docs/design.md)
  params.toml, plant_params.toml         the controller's model and the simulated rig's
  experiment.csv                         every 1 ms: measured, estimated, reference, true states,
                                         u command and actual, mode, active transition
  modes.json                             the names of the mode column's values
  summary.json, summary.txt              per-transition metrics and success, the showcase
                                         transition of the single-transition figures, tour length
  figure10_gains.png, figure11_tour.png  the paper's Figures 10 and 11 from this run
  report.html                            one self-contained page (rdip.experiment.report)
  montecarlo.json, montecarlo.txt, trials.csv, figure_montecarlo.png
                                         a robustness study (`rdip montecarlo --out`), optional
  robustness.json, robustness.txt, robustness.csv, figure_robustness*.png
                                         the per-axis robustness benchmark (`rdip robustness
                                         --out`), optional; read by runfolder_checks
                                         .read_robustness
  link_timing.json, figure_link_latency.png
                                         a run over a link (`rdip hil`): the rig's handshake,
                                         frames lost/corrupt/late, loop latency, how it ended
  .rdip-output.json                      the folder marker: writer, time, version, SHA-256 of
                                         every file (rdip.core.outputs)

Here: the names (constants and `*_name(number)` functions; nobody else spells them), the
CSV headers and formats, `RunFolderError` (an RdipError naming the file) and the readers:
`read_params`, `read_plant_params`, `read_trajectory`, `read_gains` / `read_gains_sidecar`
(`StoredGains`), `read_holds` (`StoredHold`), `read_experiment_columns`, `read_experiment_log`,
`read_figure`, `read_montecarlo`: each one file, with its own consistency checks but unchecked
against the manifest. Elsewhere: `open_run`, its checked `RunRecord` and `read_summary`
(rdip.experiment.runfolder_record); the integrity checks `run_manifest`, `verify_run_files`,
`check_run_file` (rdip.experiment.runfolder_checks); the writers `write_run_folder` (the whole
folder, complete or absent) and `write_montecarlo` (rdip.experiment.runfolder_write).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.equilibria import equilibrium_by_name
from rdip.core.errors import RdipError
from rdip.core.model import STATE_NAMES
from rdip.core.params import Params
from rdip.feedforward import files as ff_files

if TYPE_CHECKING:
    from rdip.experiment.loop import ExperimentLog
    from rdip.feedforward.files import StoredTrajectory

KIND = "run"  # the kind in the folder marker (rdip.core.outputs)
MONTECARLO_KIND = "montecarlo"
PARAMS = "params.toml"
PLANT_PARAMS = "plant_params.toml"
DESIGN = "design.toml"  # the design flown (rdip.design; also in summary.json's 'design')
EXPERIMENT = "experiment.csv"
MODES_JSON = "modes.json"
SUMMARY = "summary.json"
SUMMARY_TEXT = "summary.txt"
HOLDS = "holds.json"
FIGURE_GAINS = "figure10_gains.png"
FIGURE_TOUR = "figure11_tour.png"
REPORT = "report.html"
MONTECARLO = "montecarlo.json"
MONTECARLO_TEXT = "montecarlo.txt"
TRIALS = "trials.csv"
FIGURE_MONTECARLO = "figure_montecarlo.png"
LINK_TIMING = "link_timing.json"  # a run over a link (`rdip hil`): rdip.experiment.hil_run
FIGURE_LINK = "figure_link_latency.png"
MONTECARLO_FILES = (MONTECARLO_TEXT, MONTECARLO, TRIALS, FIGURE_MONTECARLO)
ROBUSTNESS_KIND = "robustness"  # the benchmark in a folder of its own
ROBUSTNESS = "robustness.json"  # every figure, level and setting (format ROBUSTNESS_FORMAT)
ROBUSTNESS_TEXT = "robustness.txt"  # the table `rdip robustness` prints
ROBUSTNESS_CSV = "robustness.csv"  # one row per job (header ROBUSTNESS_HEADER)
FIGURE_ROBUSTNESS = "figure_robustness.png"  # success versus level, one panel per axis
FIGURE_ROBUSTNESS_TRANSITIONS = "figure_robustness_transitions.png"  # transitions x levels
FIGURE_ROBUSTNESS_PARAMETERS = "figure_robustness_parameters.png"  # parameters x levels
ROBUSTNESS_FIGURES = (
    FIGURE_ROBUSTNESS,
    FIGURE_ROBUSTNESS_TRANSITIONS,
    FIGURE_ROBUSTNESS_PARAMETERS,
)
ROBUSTNESS_FILES = (ROBUSTNESS_TEXT, ROBUSTNESS, ROBUSTNESS_CSV, *ROBUSTNESS_FIGURES)
ROBUSTNESS_FORMAT, ROBUSTNESS_FORMAT_VERSION = "rdip-robustness", 1
ROBUSTNESS_HEADER = "axis,parameter,level,seed,transition,success,error_rad,fault"

SIGN_CONVENTION = "u = u* - K (x - x*)"
HOLD_SIGN_CONVENTION = "u = -K (x - x_ep) (u* = 0 at an equilibrium)"
GAINS_HEADER = "t," + ",".join(f"K{i}" for i in range(1, 8))
EXPERIMENT_COLUMNS = (
    *("t", "mode", "transition", "theta_meas", "alpha_meas", "beta_meas"),
    *(f"{n}_{kind}" for kind in ("est", "ref", "true") for n in STATE_NAMES),
    *("u", "u_actual"),
)
EXPERIMENT_HEADER = ",".join(EXPERIMENT_COLUMNS)
EXPERIMENT_FMT = "%.10g"
HOLDS_FORMAT, HOLDS_FORMAT_VERSION = "rdip-holds", 1
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

trajectory_name = ff_files.csv_name
trajectory_sidecar_name = ff_files.sidecar_name


def gains_name(number: int) -> str:
    return f"transition_{number:02d}_gains.csv"


def gains_sidecar_name(number: int) -> str:
    return f"transition_{number:02d}_gains.json"


def gains_continuous_name(number: int) -> str:
    return f"transition_{number:02d}_gains_continuous.csv"


class RunFolderError(RdipError):
    """A run folder is missing a file, or its files disagree with each other."""


# ---- records -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StoredGains:
    """One transition's TVLQR gains: t (n,) [s], K (n, 7) discrete (row k over [t_k, t_k + dt));
    meta the sidecar; t_c (n+1,), K_c (n+1, 7) the continuous DRE gains or None."""

    number: int
    t: np.ndarray
    K: np.ndarray
    meta: dict
    t_c: np.ndarray | None = None
    K_c: np.ndarray | None = None


@dataclass(frozen=True)
class StoredHold:
    """The hold LQR at one equilibrium as the run designed it: u = -K (x - x_ep). K_d (7,)
    discrete at dt (what the controller runs), K_c (7,) continuous, Q (7, 7), R (1, 1);
    x_ep (7,) wrapped angles; `in_schedule`: the tour holds at this equilibrium."""

    name: str
    label: str
    index: int
    x_ep: np.ndarray
    K_d: np.ndarray
    K_c: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    dt: float
    in_schedule: bool


# ---- readers -----------------------------------------------------------------------------------


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _read_json(path: Path, missing: str = "missing (is this a folder written by `rdip run`?)"):
    try:
        return json.loads(Path(path).read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise RunFolderError(f"{path}: {missing}") from None
    except UnicodeDecodeError as e:
        raise RunFolderError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except (ValueError, RecursionError) as e:
        raise RunFolderError(f"{path}: not valid JSON ({e})") from None


def _read_object(path: Path, missing: str = "missing (is this a folder written by `rdip run`?)"):
    doc = _read_json(path, missing)
    if not isinstance(doc, dict):
        raise RunFolderError(f"{path}: expected a JSON object")
    return doc


def read_params(run_dir: Path) -> Params:
    path = Path(run_dir) / PARAMS
    if not path.is_file():
        raise RunFolderError(f"{path}: missing (not a run folder?)")
    return Params.from_toml(path)


def read_plant_params(run_dir: Path) -> Params | None:
    path = Path(run_dir) / PLANT_PARAMS
    return Params.from_toml(path) if path.is_file() else None


def read_trajectory(run_dir: Path, number: int, params: Params | None = None) -> StoredTrajectory:
    """transition_KK.csv and its sidecar (rdip.feedforward.files, with its consistency checks);
    no checksums (`RunRecord.trajectory` checks those too)."""
    try:
        return ff_files.read_trajectory(Path(run_dir) / trajectory_name(number), params)
    except ff_files.TrajectoryFileError as e:
        raise RunFolderError(str(e)) from None


def _read_gains_csv(path: Path, optional: bool = False):
    if optional and not path.is_file():
        return None, None
    header, data = ff_files.read_numeric_csv(path, RunFolderError)
    if header != GAINS_HEADER or data.shape[1] != 8:
        raise RunFolderError(f"{path}: header must be '{GAINS_HEADER}'")
    if data.shape[0] < 1:
        raise RunFolderError(f"{path}: holds no gain rows")
    if not np.all(np.isfinite(data)):
        raise RunFolderError(f"{path}: contains NaN or inf")
    return data[:, 0], data[:, 1:]


def read_gains_sidecar(run_dir: Path, number: int) -> dict:
    """transition_KK_gains.json (weights, source, spikes), its sign convention, transition
    number and the types of what the readers use checked."""
    side = Path(run_dir) / gains_sidecar_name(number)
    meta = _read_object(side)
    if meta.get("sign_convention") != SIGN_CONVENTION:
        raise RunFolderError(
            f"{side}: sign convention {meta.get('sign_convention')!r}, expected {SIGN_CONVENTION!r}"
        )
    if meta.get("transition") != number or not _is_int(meta.get("transition")):
        raise RunFolderError(
            f"{side}: is the gains sidecar of transition {meta.get('transition')!r}, not of "
            f"transition {number} as its name says"
        )
    for key, n in (("Q", 7), ("R", 1)):
        v = meta.get(key)
        if v is not None and not (isinstance(v, list) and len(v) == n and all(map(_is_num, v))):
            raise RunFolderError(f"{side}: field '{key}' must be a list of {n} finite numbers")
    dt = meta.get("dt_s")
    if dt is not None and not (_is_num(dt) and dt > 0):
        raise RunFolderError(f"{side}: field 'dt_s' must be a number > 0")
    for key in ("source", "H"):
        if key in meta and not isinstance(meta[key], str):
            raise RunFolderError(f"{side}: field '{key}' must be a string")
    return meta


def read_gains(run_dir: Path, number: int) -> StoredGains:
    """The discrete gains, their sidecar (sign convention checked) and the continuous gains."""
    run_dir = Path(run_dir)
    t, K = _read_gains_csv(run_dir / gains_name(number))
    meta = read_gains_sidecar(run_dir, number)
    t_c, K_c = _read_gains_csv(run_dir / gains_continuous_name(number), optional=True)
    return StoredGains(number, t, K, meta, t_c, K_c)


_HOLD_SHAPES = {"x_ep": (7,), "K_d": (7,), "K_c": (7,), "Q": (7, 7), "R": (1, 1)}


def read_holds(run_dir: Path, params: Params | None = None) -> tuple[StoredHold, ...]:
    """holds.json, by equilibrium index. With `params`, refuse gains designed for others."""
    path = Path(run_dir) / HOLDS
    doc = _read_object(
        path,
        "missing: this run folder was written by an older rdip that did not store the hold "
        "gains; run `rdip run --out DIR` again to write a complete run folder",
    )
    if doc.get("format") != HOLDS_FORMAT or doc.get("format_version") != HOLDS_FORMAT_VERSION:
        raise RunFolderError(f"{path}: not an {HOLDS_FORMAT} v{HOLDS_FORMAT_VERSION} file")
    if doc.get("sign_convention") != HOLD_SIGN_CONVENTION:
        raise RunFolderError(f"{path}: sign convention {doc.get('sign_convention')!r}")
    if params is not None and doc.get("params_hash") != params.content_hash():
        raise RunFolderError(
            f"{path}: designed for parameters {doc.get('params_hash')}, but {PARAMS} has "
            f"{params.content_hash()}"
        )
    try:
        holds = tuple(
            StoredHold(
                str(h["name"]),
                str(h["label"]),
                _index(h["index"]),
                np.array(h["x_ep"], dtype=float),
                np.array(h["K_d"], dtype=float),
                np.array(h["K_c"], dtype=float),
                np.array(h["Q"], dtype=float),
                np.atleast_2d(np.array(h["R"], dtype=float)),
                float(h["dt_s"]),
                _bool(h["in_schedule"]),
            )
            for h in doc["holds"]
        )
    except (KeyError, TypeError, ValueError, OverflowError) as e:
        raise RunFolderError(f"{path}: malformed hold entry ({e!r})") from None
    if [h.index for h in holds] != list(range(len(holds))):
        raise RunFolderError(f"{path}: the holds must be listed by equilibrium index 0, 1, ...")
    for h in holds:
        for key, shape in _HOLD_SHAPES.items():
            a = getattr(h, key)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise RunFolderError(
                    f"{path}: hold {h.name}: '{key}' must be {' x '.join(map(str, shape))} "
                    "finite numbers"
                )
        if not (math.isfinite(h.dt) and h.dt > 0):
            raise RunFolderError(f"{path}: hold {h.name}: 'dt_s' must be a number > 0")
        try:
            ep = equilibrium_by_name(h.name)
        except KeyError:
            raise RunFolderError(f"{path}: hold {h.name!r} is no equilibrium") from None
        if ep.index != h.index:
            raise RunFolderError(f"{path}: hold {h.name} listed at index {h.index}")
    return holds


def _index(v) -> int:
    if not _is_int(v):
        raise TypeError(f"index {v!r} is not an integer")
    return v


def _bool(v) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"in_schedule {v!r} is not true or false")
    return v


def read_experiment_columns(run_dir: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named columns of experiment.csv (as floats), read by header name."""
    path = Path(run_dir) / EXPERIMENT
    if not path.is_file():
        raise RunFolderError(f"{Path(run_dir)}: no {EXPERIMENT} (is it a folder of `rdip run`?)")
    with path.open("rb") as fh:
        try:
            header = fh.readline().decode("utf-8").strip().split(",")
        except UnicodeDecodeError as e:
            raise RunFolderError(f"{path}: not UTF-8 text ({e.reason})") from None
    missing = [c for c in names if c not in header]
    if missing:
        raise RunFolderError(f"{path}: missing column(s) {', '.join(missing)}")
    cols = [header.index(c) for c in names]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    except (ValueError, UnicodeDecodeError) as e:
        raise RunFolderError(f"{path}: not a numeric CSV ({str(e).splitlines()[0]})") from None
    if data.shape[0] < 1 or not np.all(np.isfinite(data)):
        raise RunFolderError(f"{path}: no rows, or NaN / inf in columns {', '.join(names)}")
    return {c: data[:, i] for i, c in enumerate(names)}


def read_experiment_log(run_dir: Path) -> ExperimentLog:
    """experiment.csv as the runner's `ExperimentLog` (to its 10 significant digits); the fault
    reason and the safe-stop record from summary.json when present."""
    from rdip.experiment.loop import ExperimentLog

    c = read_experiment_columns(run_dir, EXPERIMENT_COLUMNS)

    def block(suffix: str, names=STATE_NAMES) -> np.ndarray:
        return np.column_stack([c[f"{n}_{suffix}"] for n in names])

    summary_path = Path(run_dir) / SUMMARY
    fault = _read_object(summary_path).get("fault") if summary_path.is_file() else None
    record = fault if isinstance(fault, dict) else None  # older runs: the reason alone
    reason = record.get("reason") if record is not None else fault
    return ExperimentLog(
        c["t"],
        block("meas", STATE_NAMES[:3]),
        block("true"),
        block("est"),
        block("ref"),
        c["u"],
        c["u_actual"],
        c["mode"].astype(np.int8),
        c["transition"].astype(np.int16),
        reason,
        record,
    )


def read_figure(run_dir: Path, name: str) -> bytes | None:
    """A PNG of the folder (FIGURE_GAINS, FIGURE_TOUR, FIGURE_MONTECARLO); None when absent or
    not a PNG."""
    try:
        data = (Path(run_dir) / name).read_bytes()
    except FileNotFoundError:
        return None
    return data if data.startswith(PNG_SIGNATURE) else None


def read_link_timing(run_dir: Path) -> dict | None:
    """link_timing.json of a run over a link (`rdip hil`), or None for a simulated run."""
    path = Path(run_dir) / LINK_TIMING
    if not path.is_file():
        return None
    doc = _read_json(path)
    if not isinstance(doc, dict):
        raise RunFolderError(f"{path}: expected a JSON object")
    return doc


def read_montecarlo(run_dir: Path) -> dict | None:
    """montecarlo.json, or None when the folder holds no robustness study."""
    path = Path(run_dir) / MONTECARLO
    return _read_json(path) if path.is_file() else None
