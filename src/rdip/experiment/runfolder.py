"""The run folder of `rdip run --out DIR`: the one module that knows its layout.

  transition_KK.csv / .json              feedforward (format: rdip.feedforward.files)
  transition_KK_gains.csv / .json        discrete 1 kHz TVLQR gains the controller runs
                                         (header t,K1..K7; u = u* - K (x - x*))
  transition_KK_gains_continuous.csv     continuous DRE gains at the same times (comparison)
  holds.json                             the hold LQR of every equilibrium: K_d (discrete, what
                                         the controller runs in a hold), K_c, Q, R, dt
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
  .rdip-output.json                      the folder marker: writer, time, version, SHA-256 of
                                         every file (rdip.core.outputs)

Here: the names (constants and `*_name(number)` functions; nobody else spells them), the
CSV headers and formats, and the readers: `open_run` (a `RunRecord`: summary, parameters,
showcase transition), `read_summary`, `read_params`, `read_plant_params`, `read_trajectory`,
`read_gains` / `read_gains_sidecar` (`StoredGains`), `read_holds` (`StoredHold`),
`read_experiment_columns`, `read_experiment_log`, `read_figure`, `read_montecarlo`. They raise
`RunFolderError` (an RdipError) naming the file. The writers, `write_run_folder` (the whole
folder, complete or absent) and `write_montecarlo`, are in rdip.experiment.runfolder_write.
"""

from __future__ import annotations

import json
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
MONTECARLO_FILES = (MONTECARLO_TEXT, MONTECARLO, TRIALS, FIGURE_MONTECARLO)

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


@dataclass(frozen=True)
class RunRecord:
    """The facts of a run folder every reader needs: summary.json, the controller's parameters
    (hash checked against the summary's) and the rig's (None when absent)."""

    path: Path
    summary: dict
    params: Params
    plant_params: Params | None
    showcase_transition: int

    @property
    def order(self) -> list[int]:
        return [int(m["number"]) for m in self.summary["transitions"]]

    @property
    def n_succeeded(self) -> int:
        return sum(bool(m["success"]) for m in self.summary["transitions"])

    @property
    def tour_duration_s(self) -> float:
        if "tour_duration_s" in self.summary:
            return float(self.summary["tour_duration_s"])
        starts = [m["start_s"] for m in self.summary["transitions"]]  # older runs: 5 s cycles
        return starts[-1] + (starts[1] - starts[0] if len(starts) > 1 else starts[0])

    @property
    def rdip_version(self) -> str:
        return str(self.summary.get("rdip_version", "unknown"))


# ---- readers -----------------------------------------------------------------------------------


def _read_json(path: Path, missing: str = "missing (is this a folder written by `rdip run`?)"):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{path}: {missing}") from None
    except json.JSONDecodeError as e:
        raise RunFolderError(f"{path}: not valid JSON ({e})") from None


def read_summary(run_dir: Path) -> dict:
    summary = _read_json(Path(run_dir) / SUMMARY, "missing (is this a finished run folder?)")
    if not summary.get("transitions"):
        raise RunFolderError(f"{Path(run_dir) / SUMMARY}: lists no transitions")
    return summary


def read_params(run_dir: Path) -> Params:
    path = Path(run_dir) / PARAMS
    if not path.is_file():
        raise RunFolderError(f"{path}: missing (not a run folder?)")
    return Params.from_toml(path)


def read_plant_params(run_dir: Path) -> Params | None:
    path = Path(run_dir) / PLANT_PARAMS
    return Params.from_toml(path) if path.is_file() else None


def open_run(run_dir: Path) -> RunRecord:
    """summary.json, params.toml and plant_params.toml of a finished run folder, cross-checked."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFolderError(f"{run_dir}: no such run folder")
    params = read_params(run_dir)
    summary = read_summary(run_dir)
    phash = params.content_hash()
    if summary.get("params_hash") not in (None, phash):
        raise RunFolderError(
            f"{run_dir}: {SUMMARY} was written for parameters {summary['params_hash']} but "
            f"{PARAMS} has {phash}"
        )
    showcase = summary.get("showcase_transition")
    if showcase is None:  # older runs: the catalogue's rule on the trajectory sidecars
        numbers = [int(m["number"]) for m in summary["transitions"]]
        showcase = _showcase_from_sidecars(run_dir, numbers)
    return RunRecord(run_dir, summary, params, read_plant_params(run_dir), int(showcase))


def _showcase_from_sidecars(run_dir: Path, numbers: list[int]) -> int:
    for n in numbers:
        tr = _read_json(run_dir / trajectory_sidecar_name(n)).get("transition", {})
        try:
            start, end = equilibrium_by_name(tr["start"]), equilibrium_by_name(tr["end"])
        except (KeyError, TypeError):
            continue
        if not any(start.ups) and all(end.ups):  # as rdip.feedforward.catalogue.showcase
            return n
    return numbers[0]


def read_trajectory(run_dir: Path, number: int, params: Params | None = None) -> StoredTrajectory:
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
    if not np.all(np.isfinite(data)):
        raise RunFolderError(f"{path}: contains NaN or inf")
    return data[:, 0], data[:, 1:]


def read_gains_sidecar(run_dir: Path, number: int) -> dict:
    """transition_KK_gains.json (weights, source, spikes), its sign convention checked."""
    side = Path(run_dir) / gains_sidecar_name(number)
    meta = _read_json(side)
    if meta.get("sign_convention") != SIGN_CONVENTION:
        raise RunFolderError(
            f"{side}: sign convention {meta.get('sign_convention')!r}, expected {SIGN_CONVENTION!r}"
        )
    return meta


def read_gains(run_dir: Path, number: int) -> StoredGains:
    """The discrete gains, their sidecar (sign convention checked) and the continuous gains."""
    run_dir = Path(run_dir)
    t, K = _read_gains_csv(run_dir / gains_name(number))
    meta = read_gains_sidecar(run_dir, number)
    t_c, K_c = _read_gains_csv(run_dir / gains_continuous_name(number), optional=True)
    return StoredGains(number, t, K, meta, t_c, K_c)


def read_holds(run_dir: Path, params: Params | None = None) -> tuple[StoredHold, ...]:
    """holds.json, by equilibrium index. With `params`, refuse gains designed for others."""
    path = Path(run_dir) / HOLDS
    doc = _read_json(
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
                h["name"],
                h["label"],
                int(h["index"]),
                np.array(h["x_ep"], dtype=float),
                np.array(h["K_d"], dtype=float),
                np.array(h["K_c"], dtype=float),
                np.array(h["Q"], dtype=float),
                np.atleast_2d(np.array(h["R"], dtype=float)),
                float(h["dt_s"]),
                bool(h["in_schedule"]),
            )
            for h in doc["holds"]
        )
    except (KeyError, TypeError, ValueError) as e:
        raise RunFolderError(f"{path}: malformed hold entry ({e!r})") from None
    if [h.index for h in holds] != list(range(len(holds))):
        raise RunFolderError(f"{path}: the holds must be listed by equilibrium index 0, 1, ...")
    return holds


def read_experiment_columns(run_dir: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named columns of experiment.csv (as floats), read by header name."""
    path = Path(run_dir) / EXPERIMENT
    if not path.is_file():
        raise RunFolderError(f"{Path(run_dir)}: no {EXPERIMENT} (is it a folder of `rdip run`?)")
    with path.open() as fh:
        header = fh.readline().strip().split(",")
    missing = [c for c in names if c not in header]
    if missing:
        raise RunFolderError(f"{path}: missing column(s) {', '.join(missing)}")
    cols = [header.index(c) for c in names]
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    return {c: data[:, i] for i, c in enumerate(names)}


def read_experiment_log(run_dir: Path) -> ExperimentLog:
    """experiment.csv as the runner's `ExperimentLog` (to its 10 significant digits); the fault
    reason from summary.json when present."""
    from rdip.experiment.loop import ExperimentLog

    c = read_experiment_columns(run_dir, EXPERIMENT_COLUMNS)

    def block(suffix: str, names=STATE_NAMES) -> np.ndarray:
        return np.column_stack([c[f"{n}_{suffix}"] for n in names])

    summary_path = Path(run_dir) / SUMMARY
    fault = _read_json(summary_path).get("fault") if summary_path.is_file() else None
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
        fault,
    )


def read_figure(run_dir: Path, name: str) -> bytes | None:
    """A PNG of the folder (FIGURE_GAINS, FIGURE_TOUR, FIGURE_MONTECARLO); None when absent or
    not a PNG."""
    try:
        data = (Path(run_dir) / name).read_bytes()
    except FileNotFoundError:
        return None
    return data if data.startswith(PNG_SIGNATURE) else None


def read_montecarlo(run_dir: Path) -> dict | None:
    """montecarlo.json, or None when the folder holds no robustness study."""
    path = Path(run_dir) / MONTECARLO
    return _read_json(path) if path.is_file() else None
