"""The layout of a run folder (`rdip run --out DIR`): the name of every file in it (nobody
else spells them), its error, the JSON primitives its readers share, and the readers of its
single files (parameters, a trajectory, the link's timing).

  transition_KK.csv / .json              feedforward (format: rdip.feedforward.files)
  transition_KK_gains.csv / .json        discrete 1 kHz TVLQR gains the controller runs
                                         (header t,K1..K7; u = u* - K (x - x*)); records.gains
  transition_KK_gains_continuous.csv     continuous DRE gains at the same times (comparison)
  holds.json                             the hold LQR of every equilibrium: K_d (discrete, what
                                         the controller runs in a hold), K_c, Q, R, dt
  design.toml                            the design the run flew (rdip.design; docs/reference/design.md)
  params.toml, plant_params.toml         the controller's model and the simulated rig's
  experiment.csv, modes.json             every 1 ms: measured, estimated, reference, true
                                         states, u command and actual, mode, active transition;
                                         the names of the mode column's values (records.log)
  summary.json, summary.txt              per-transition metrics and success, the showcase
                                         transition of the single-transition figures, tour length
  figure10_gains.png, figure11_tour.png  the paper's Figures 10 and 11 from this run (rdip.viz)
  report.html                            one self-contained page (rdip.experiment.report)
  link_timing.json, figure_link_latency.png
                                         a run over a link (`rdip hil`): the rig's handshake,
                                         frames lost/corrupt/late, loop latency, how it ended
  .rdip-output.json                      the folder marker: writer, time, version, SHA-256 of
                                         every file (rdip.core.marker)

A run folder may also hold a Monte Carlo study (rdip.experiment.records.montecarlo) and the
robustness benchmark (rdip.experiment.records.robustness), added beside its files.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.feedforward import files as ff_files

if TYPE_CHECKING:
    from rdip.feedforward.files import StoredTrajectory

KIND = "run"  # the kind in the folder marker (rdip.core.marker)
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
LINK_TIMING = "link_timing.json"  # a run over a link (`rdip hil`): rdip.experiment.tour.hil
FIGURE_LINK = "figure_link_latency.png"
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


def is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def is_num(v) -> bool:
    """A finite JSON number (not a boolean)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def read_json(path: Path, missing: str = "missing (is this a folder written by `rdip run`?)"):
    from rdip.core.fileio import DATA_LIMIT, read_input

    if not Path(path).exists() and not Path(path).is_symlink():
        raise RunFolderError(f"{path}: {missing}")
    data = read_input(path, RunFolderError, "JSON file", DATA_LIMIT)
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise RunFolderError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except (ValueError, RecursionError) as e:
        raise RunFolderError(f"{path}: not valid JSON ({e})") from None


def read_object(path: Path, missing: str = "missing (is this a folder written by `rdip run`?)"):
    doc = read_json(path, missing)
    if not isinstance(doc, dict):
        raise RunFolderError(f"{path}: expected a JSON object")
    return doc


def json_text(doc) -> str:
    return json.dumps(doc, indent=1) + "\n"


def csv_text(header: str, cols: list[np.ndarray], fmt: str = "%.17g") -> str:
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), fmt=fmt, delimiter=",", header=header, comments="")
    return buf.getvalue()


def read_figure(run_dir: Path, name: str) -> bytes | None:
    """A PNG of the folder; None when absent or not a PNG."""
    from rdip.core.fileio import DATA_LIMIT, read_input

    path = Path(run_dir) / name
    if not path.is_file():
        return None
    data = read_input(path, RunFolderError, "PNG figure", DATA_LIMIT)
    return data if data.startswith(PNG_SIGNATURE) else None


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


def read_link_timing(run_dir: Path) -> dict | None:
    """link_timing.json of a run over a link (`rdip hil`), or None for a simulated run."""
    path = Path(run_dir) / LINK_TIMING
    return read_object(path) if path.is_file() else None
