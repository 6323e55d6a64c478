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
`read_experiment_columns`, `read_experiment_log`, `read_figure`, `read_montecarlo` (each one
file, unchecked against the manifest: the `RunRecord` methods below check first), and the
integrity checks `run_manifest`, `verify_run_files`, `check_run_file`. They raise
`RunFolderError` (an RdipError) naming the file. The writers, `write_run_folder` (the whole
folder, complete or absent) and `write_montecarlo`, are in rdip.experiment.runfolder_write.

Integrity (what `rdip export`, the report, `rdip animate` and `rdip identify --params
RUN/params.toml` rely on). `open_run` checks the folder's marker (kind `KIND`) and the SHA-256 of
the files it reads; the `RunRecord` methods `trajectory`, `gains`, `gains_sidecar`, `holds`,
`experiment_columns` and `figure` check the checksums of their files before reading them, and
what they read for consistency: the sidecar's transition number is the file name's and a number
of the summary; the trajectory file is consistent in itself (rdip.feedforward.files: endpoints
against the sidecar's x0 / xT to 1e-8, which are the states of the equilibria it names, rows of
T at the sample rate, CSV = the knots' interpolant, limits, energy); the summary flew it for T;
its verification passed; the gains sidecar is that transition's and the gains have one row per
control step of the trajectory; the hold gains have their shapes; experiment.csv flies only the
summary's transitions; the summary's times are ordered and bounded. Any failure:
RunFolderError naming the file, one line. A changed file is
refused even when it would pass the consistency checks (and a re-signed or unmarked folder still
meets those checks).

A run folder of an older rdip has no marker: it is read with one warning line (its files cannot
be checked against what rdip wrote; `warn`, default stderr) and with every consistency check
(decided so: refusing would strand every older run, and the consistency checks alone already
refuse a swapped sidecar or an edited row). A marker that is present
but unreadable, or of another kind (a solve or Monte Carlo folder), is refused. The robustness
study files (`MONTECARLO_FILES`) are read unchecked by the report: `rdip montecarlo` rewrites
them (after verifying the run's files) just before it rebuilds the report and re-signs the folder.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.equilibria import equilibrium_by_name
from rdip.core.errors import RdipError
from rdip.core.model import STATE_NAMES
from rdip.core.outputs import MARKER, folder_problems, read_marker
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


def _warn_stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---- the manifest ------------------------------------------------------------------------------


def run_manifest(run_dir: Path, warn: Callable[[str], None] | None = None) -> dict | None:
    """The checksum manifest ({file: SHA-256}) of a run folder's marker; None, with one warning
    line on `warn` (default: stderr), for a folder of an older rdip that has no marker. A marker
    that cannot be read, or of another kind than `KIND`, is refused."""
    run_dir = Path(run_dir)
    path = run_dir / MARKER
    if not path.exists() and not path.is_symlink():
        (warn or _warn_stderr)(
            f"warning: {run_dir}: no checksum manifest ({MARKER}; a folder of an older rdip?): "
            "its files cannot be checked against what rdip wrote; reading it with the "
            "consistency checks only"
        )
        return None
    marker = read_marker(run_dir)
    if marker is None:
        raise RunFolderError(
            f"{path}: unreadable or not an rdip marker; the folder cannot be verified"
        )
    if marker.get("kind") != KIND:
        raise RunFolderError(
            f"{run_dir}: is an rdip {marker.get('kind')!r} folder, not a run folder of `rdip run`"
        )
    return marker["files"]


def verify_run_files(run_dir: Path, manifest: dict | None, names: Iterable[str]) -> None:
    """Refuse (RunFolderError naming the file) any of `names` that is not what rdip wrote: changed
    since (checksum), missing though listed, or present though not listed. Absent and unlisted
    (an optional file): fine. With no manifest (an older folder): nothing to check."""
    if manifest is None:
        return
    run_dir = Path(run_dir)
    for name in names:
        path = run_dir / name
        if name not in manifest:
            if path.exists() or path.is_symlink():
                raise RunFolderError(
                    f"{path}: not in the run folder's checksum manifest (added after rdip wrote "
                    "the folder); rdip does not read it"
                )
            continue
        problems = folder_problems(run_dir, KIND, [name])
        if problems:
            raise RunFolderError(
                f"{problems[0]}; rdip refuses to use it: restore the file or run `rdip run` again"
            )


def check_run_file(path: Path, warn: Callable[[str], None] | None = None) -> None:
    """Before a file of an rdip folder is read on its own (`rdip identify --params
    RUN/params.toml`): when its folder carries a marker listing it, its checksum must match; a
    run folder of an older rdip (no marker, a summary.json) gets a warning line and, for
    params.toml / plant_params.toml, the summary's parameter hash is checked. A file the folder
    does not list, or one outside any rdip folder, is the user's own: nothing to check."""
    path = Path(path)
    folder = path.parent
    marker_path = folder / MARKER
    if marker_path.exists():
        marker = read_marker(folder)
        if marker is None:
            raise RunFolderError(f"{marker_path}: unreadable; {path} cannot be verified")
        if path.name in marker["files"]:
            problems = folder_problems(folder, None, [path.name])
            if problems:
                raise RunFolderError(
                    f"{problems[0]}; rdip refuses to use it: restore it or write a new file"
                )
        return
    summary_path = folder / SUMMARY
    hash_key = {PARAMS: "params_hash", PLANT_PARAMS: "plant_params_hash"}.get(path.name)
    if not summary_path.is_file() or hash_key is None:
        return
    (warn or _warn_stderr)(
        f"warning: {folder}: a run folder without a checksum manifest ({MARKER}; an older rdip?): "
        f"{path.name} cannot be checked against what rdip wrote"
    )
    want = _read_object(summary_path).get(hash_key)
    if want is not None and Params.from_toml(path).content_hash() != want:
        raise RunFolderError(
            f"{path}: has parameters {Params.from_toml(path).content_hash()}, but {SUMMARY} of its "
            f"run folder records {want}; it was changed after the run"
        )


# ---- the record of a run -----------------------------------------------------------------------


@dataclass(frozen=True)
class RunRecord:
    """The facts of a run folder every reader needs: summary.json, the controller's parameters
    (hash checked against the summary's) and the rig's (None when absent); `manifest` the
    checksums of the marker (None: an older folder without one). Its methods read the other
    files, each checked first against the manifest and then for consistency (module docstring)."""

    path: Path
    summary: dict
    params: Params
    plant_params: Params | None
    showcase_transition: int
    manifest: dict | None = None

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

    def metrics(self, number: int) -> dict:
        for m in self.summary["transitions"]:
            if m["number"] == number:
                return m
        raise RunFolderError(f"{self.path / SUMMARY}: lists no transition {number}")

    def verify(self, *names: str) -> None:
        """Refuse any of `names` that is not what rdip wrote (`verify_run_files`)."""
        verify_run_files(self.path, self.manifest, names)

    def trajectory(self, number: int) -> StoredTrajectory:
        """transition_KK.csv / .json, checked: checksums, the file's own consistency (for the
        controller's parameters), the summary's number and duration, a passed verification."""
        m = self.metrics(number)
        self.verify(trajectory_name(number), trajectory_sidecar_name(number))
        stored = read_trajectory(self.path, number, self.params)
        side = self.path / trajectory_sidecar_name(number)
        T = stored.transition.T
        if "duration_s" in m and not abs(float(m["duration_s"]) - T) <= 1e-9:
            raise RunFolderError(
                f"{side}: T = {T:g} s, but {SUMMARY} flew transition {number} for "
                f"{m['duration_s']:g} s"
            )
        if stored.meta["verification"]["passed"] is not True:
            raise RunFolderError(f"{side}: its verification did not pass; it is never flown")
        return stored

    def gains_sidecar(self, number: int) -> dict:
        self.verify(gains_sidecar_name(number))
        return read_gains_sidecar(self.path, number)

    def gains(self, number: int, stored: StoredTrajectory | None = None) -> StoredGains:
        """The gains of transition `number`, checked; with `stored` (its trajectory), one gain
        row per control step of it: the trajectory's first n = T / dt sample times."""
        self.verify(gains_name(number), gains_sidecar_name(number), gains_continuous_name(number))
        g = read_gains(self.path, number)
        if stored is not None:
            path = self.path / gains_name(number)
            s = stored.sampled
            n = g.K.shape[0]
            if s.t.size != n + 1 or np.max(np.abs(s.t[:n] - g.t)) > 1e-9:
                raise RunFolderError(
                    f"{path}: {n} gain rows do not match the {s.t.size} samples of "
                    f"{trajectory_name(number)} (expected one gain row per control step, "
                    "T / dt = n)"
                )
            dt = float(g.meta.get("dt_s", s.t[1] - s.t[0]))
            if n > 1 and np.max(np.abs(np.diff(g.t) - dt)) > 1e-9:
                raise RunFolderError(f"{path}: times are not spaced by dt = {dt} s")
        return g

    def holds(self) -> tuple[StoredHold, ...]:
        self.verify(HOLDS)
        return read_holds(self.path, self.params)

    def experiment_columns(self, names: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Columns of experiment.csv (checked); its transition column names only the summary's
        transitions."""
        self.verify(EXPERIMENT)
        c = read_experiment_columns(self.path, names)
        if "transition" in c:
            flown = set(np.unique(c["transition"]).tolist()) - {0.0}
            unknown = sorted(flown - set(self.order))
            if unknown:
                raise RunFolderError(
                    f"{self.path / EXPERIMENT}: flies transition {unknown[0]:g}, which "
                    f"{SUMMARY} does not list ({self.order})"
                )
        return c

    def figure(self, name: str) -> bytes | None:
        self.verify(name)
        return read_figure(self.path, name)


def open_run(run_dir: Path, warn: Callable[[str], None] | None = None) -> RunRecord:
    """summary.json, params.toml and plant_params.toml of a finished run folder, checked against
    the folder's manifest (`run_manifest`; `warn` gets the line about an older folder without
    one) and cross-checked."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFolderError(f"{run_dir}: no such run folder")
    manifest = run_manifest(run_dir, warn)
    verify_run_files(run_dir, manifest, (PARAMS, SUMMARY, PLANT_PARAMS))
    params = read_params(run_dir)
    summary = read_summary(run_dir)
    phash = params.content_hash()
    if summary.get("params_hash") not in (None, phash):
        raise RunFolderError(
            f"{run_dir}: {SUMMARY} was written for parameters {summary['params_hash']} but "
            f"{PARAMS} has {phash}"
        )
    plant = read_plant_params(run_dir)
    want = summary.get("plant_params_hash")
    if plant is not None and want is not None and plant.content_hash() != want:
        raise RunFolderError(
            f"{run_dir / PLANT_PARAMS}: has parameters {plant.content_hash()}, but {SUMMARY} "
            f"records {want} for the simulated rig"
        )
    numbers = [m["number"] for m in summary["transitions"]]
    showcase = summary.get("showcase_transition")
    if showcase is None:  # older runs: the catalogue's rule on the trajectory sidecars
        showcase = _showcase_from_sidecars(run_dir, numbers)
    elif not _is_int(showcase) or showcase not in numbers:
        raise RunFolderError(
            f"{run_dir / SUMMARY}: showcase_transition {showcase!r} is none of its transitions"
        )
    return RunRecord(run_dir, summary, params, plant, int(showcase), manifest)


def _showcase_from_sidecars(run_dir: Path, numbers: list[int]) -> int:
    for n in numbers:
        tr = _read_json(run_dir / trajectory_sidecar_name(n))
        tr = tr.get("transition", {}) if isinstance(tr, dict) else {}
        try:
            start, end = equilibrium_by_name(tr["start"]), equilibrium_by_name(tr["end"])
        except (KeyError, TypeError):
            continue
        if not any(start.ups) and all(end.ups):  # as rdip.feedforward.catalogue.showcase
            return n
    return numbers[0]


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


MAX_TOUR_S = 1e7  # a summary time beyond this (116 days) is no run's


def read_summary(run_dir: Path) -> dict:
    """summary.json; its transitions: objects with a unique integer 'number' >= 1, 'start_s'
    >= 0 (increasing), 'duration_s' > 0 and a boolean 'success'."""
    path = Path(run_dir) / SUMMARY
    summary = _read_object(path, "missing (is this a finished run folder?)")
    trs = summary.get("transitions")
    if not trs or not isinstance(trs, list):
        raise RunFolderError(f"{path}: lists no transitions")
    last = -math.inf
    for i, m in enumerate(trs):
        where = f"{path}: transitions[{i}]"
        if not isinstance(m, dict):
            raise RunFolderError(f"{where}: expected an object")
        if not (_is_int(m.get("number")) and m["number"] >= 1):
            raise RunFolderError(f"{where}: 'number' must be an integer >= 1")
        start, dur = m.get("start_s"), m.get("duration_s", 1.0)
        if not (_is_num(start) and 0 <= start <= MAX_TOUR_S and start > last):
            raise RunFolderError(
                f"{where}: 'start_s' must be a number in [0, {MAX_TOUR_S:g}] s, increasing"
            )
        if not (_is_num(dur) and 0 < dur <= MAX_TOUR_S):
            raise RunFolderError(f"{where}: 'duration_s' must be a number in (0, {MAX_TOUR_S:g}] s")
        if not isinstance(m.get("success"), bool):
            raise RunFolderError(f"{where}: 'success' must be true or false")
        last = start
    numbers = [m["number"] for m in trs]
    if len(set(numbers)) != len(numbers):
        raise RunFolderError(f"{path}: a transition number appears twice")
    if "tour_duration_s" in summary:
        end = summary["tour_duration_s"]
        if not (_is_num(end) and last < end <= MAX_TOUR_S):
            raise RunFolderError(
                f"{path}: 'tour_duration_s' must be a number in (last start_s, {MAX_TOUR_S:g}] s"
            )
    return summary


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


def read_montecarlo(run_dir: Path) -> dict | None:
    """montecarlo.json, or None when the folder holds no robustness study."""
    path = Path(run_dir) / MONTECARLO
    return _read_json(path) if path.is_file() else None
