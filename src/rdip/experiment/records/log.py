"""The flight's log in a run folder, written and read here: experiment.csv (every 1 ms:
measured, estimated, reference and true states, the command and the acceleration delivered,
the mode and the active transition) and modes.json (the names of the mode column's values)."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.model import STATE_NAMES
from rdip.experiment.records.layout import (
    EXPERIMENT,
    MODES_JSON,
    SUMMARY,
    RunFolderError,
    csv_text,
    read_object,
)

if TYPE_CHECKING:
    from rdip.experiment.flight.loop import ExperimentLog

EXPERIMENT_COLUMNS = (
    *("t", "mode", "transition", "theta_meas", "alpha_meas", "beta_meas"),
    *(f"{n}_{kind}" for kind in ("est", "ref", "true") for n in STATE_NAMES),
    *("u", "u_actual"),
)
EXPERIMENT_HEADER = ",".join(EXPERIMENT_COLUMNS)
EXPERIMENT_FMT = "%.10g"


def log_files(log: ExperimentLog) -> dict[str, str]:
    """{file name: text} of experiment.csv and modes.json for `log`."""
    from rdip.experiment.flight.loop import MODES

    cols = [log.t, log.mode, log.transition, log.y, log.x_est, log.x_ref, log.x_true]
    return {
        EXPERIMENT: csv_text(EXPERIMENT_HEADER, [*cols, log.u, log.u_actual], EXPERIMENT_FMT),
        MODES_JSON: json.dumps({"mode": list(MODES)}) + "\n",
    }


def read_experiment_columns(run_dir: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The named columns of experiment.csv (as floats), read by header name."""
    from rdip.core.fileio import DATA_LIMIT, read_input

    path = Path(run_dir) / EXPERIMENT
    if not path.exists() and not path.is_symlink():
        raise RunFolderError(f"{Path(run_dir)}: no {EXPERIMENT} (is it a folder of `rdip run`?)")
    raw = read_input(path, RunFolderError, "experiment log (CSV)", DATA_LIMIT)
    try:
        header = raw[: raw.find(b"\n")].decode("utf-8").strip().split(",")
    except UnicodeDecodeError as e:
        raise RunFolderError(f"{path}: not UTF-8 text ({e.reason})") from None
    missing = [c for c in names if c not in header]
    if missing:
        raise RunFolderError(f"{path}: missing column(s) {', '.join(missing)}")
    cols = [header.index(c) for c in names]
    try:
        data = np.loadtxt(io.BytesIO(raw), delimiter=",", skiprows=1, usecols=cols, ndmin=2)
    except (ValueError, UnicodeDecodeError) as e:
        raise RunFolderError(f"{path}: not a numeric CSV ({str(e).splitlines()[0]})") from None
    if data.shape[0] < 1 or not np.all(np.isfinite(data)):
        raise RunFolderError(f"{path}: no rows, or NaN / inf in columns {', '.join(names)}")
    return {c: data[:, i] for i, c in enumerate(names)}


def read_experiment_log(run_dir: Path) -> ExperimentLog:
    """experiment.csv as the runner's `ExperimentLog` (to its 10 significant digits); the fault
    reason and the safe-stop record from summary.json when present."""
    from rdip.experiment.flight.loop import ExperimentLog

    c = read_experiment_columns(run_dir, EXPERIMENT_COLUMNS)

    def block(suffix: str, names=STATE_NAMES) -> np.ndarray:
        return np.column_stack([c[f"{n}_{suffix}"] for n in names])

    summary_path = Path(run_dir) / SUMMARY
    fault = read_object(summary_path).get("fault") if summary_path.is_file() else None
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
