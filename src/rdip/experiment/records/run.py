"""The run folder as a whole (its files: rdip.experiment.records.layout): written complete or
absent (`write_run_folder`), and read checked (`open_run` and its `RunRecord`).

Writing: every file of the run is staged, the consumers' files (figures, the report:
`finish(stage)`) are added last, and the folder is signed and renamed into place
(rdip.core.outputs). Reading: `open_run` checks the folder's marker (`run_manifest`) and the
SHA-256 of the files it reads; the `RunRecord` methods `trajectory`, `gains`, `gains_sidecar`,
`holds`, `experiment_columns` and `figure` check the checksums of their files before reading
them, and what they read for consistency: the sidecar's transition number is the file name's
and a number of the summary; the trajectory file is consistent in itself
(rdip.feedforward.files); the summary flew it for T; its verification passed; the gains have one
row per control step of the trajectory; experiment.csv flies only the summary's transitions;
the summary's times are ordered and bounded. Any failure: RunFolderError naming the file.

A run folder of an older rdip has no marker: it is read with one warning line (its files cannot
be checked against what rdip wrote; `warn`, default stderr) and with every consistency check
(refusing would strand every older run, and the consistency checks alone already refuse a
swapped sidecar or an edited row). A marker that is present but unreadable, or of another kind
(a solve or Monte Carlo folder), is refused.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.equilibria import equilibrium_by_name
from rdip.core.fileio import atomic_write_text
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.marker import MARKER, folder_problems, read_marker
from rdip.core.outputs import output_folder
from rdip.core.params import Params
from rdip.experiment.records.gains import (
    StoredGains,
    StoredHold,
    holds_text,
    read_gains,
    read_gains_sidecar,
    read_holds,
    tracking_files,
)
from rdip.experiment.records.layout import (
    DESIGN,
    EXPERIMENT,
    HOLDS,
    KIND,
    PARAMS,
    PLANT_PARAMS,
    SUMMARY,
    SUMMARY_TEXT,
    RunFolderError,
    gains_continuous_name,
    gains_name,
    gains_sidecar_name,
    is_int,
    is_num,
    json_text,
    read_figure,
    read_json,
    read_object,
    read_params,
    read_plant_params,
    read_trajectory,
    trajectory_name,
    trajectory_sidecar_name,
)
from rdip.experiment.records.log import log_files, read_experiment_columns

if TYPE_CHECKING:
    from rdip.experiment.tour.run import RunResult
    from rdip.feedforward.files import StoredTrajectory


# ---- writing -----------------------------------------------------------------------------------


def write_run_folder(
    out: Path,
    res: RunResult,
    summary: dict,
    summary_text: str,
    finish: Callable[[Path], None] | None = None,
    force: bool = False,
    cache_dir: Path | None = None,
) -> None:
    """Write the whole run folder atomically (complete or absent): the run's own files, then
    `finish(stage)` (what consumers add: the figures, a HIL run's link timing, report.html,
    built from the staged files). `summary` / `summary_text`: summary.json / summary.txt."""
    from rdip.feedforward.batch import write_items

    with output_folder(Path(out), KIND, force, cache_dir) as stage:
        write_items(stage, res.items)
        files = {}
        for number, g in res.tracking.items():
            files.update(tracking_files(number, g, res.design))
        files[HOLDS] = holds_text(res.holds, res.schedule, res.params, res.design)
        files.update(log_files(res.log))
        files[SUMMARY] = json_text(summary)
        files[SUMMARY_TEXT] = summary_text + "\n"
        for name, text in files.items():
            atomic_write_text(stage / name, text)
        res.params.to_toml(stage / PARAMS, {"role": "controller model"})
        res.design.to_toml(stage / DESIGN, {"role": "the design this run flew"})
        plant_meta = (
            {
                "role": "the rig's parameters are unknown (a run over a link): the controller's "
                "model repeated",
                "profile": res.profile.name,
            }
            if res.plant_kind == "hil"
            else {"role": "simulated rig", "profile": res.profile.name, "seed": res.seed}
        )
        res.plant_params.to_toml(stage / PLANT_PARAMS, plant_meta)
        if finish is not None:
            finish(stage)


# ---- the manifest ------------------------------------------------------------------------------


def _warn_stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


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
    want = read_object(summary_path).get(hash_key)
    if want is not None and Params.from_toml(path).content_hash() != want:
        raise RunFolderError(
            f"{path}: has parameters {Params.from_toml(path).content_hash()}, but {SUMMARY} of its "
            f"run folder records {want}; it was changed after the run"
        )


# ---- reading -----------------------------------------------------------------------------------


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
        c = read_experiment_columns(self.path, tuple(dict.fromkeys(("t", *names))))
        self._check_time(c["t"])
        if "transition" in c:
            flown = set(np.unique(c["transition"]).tolist()) - {0.0}
            unknown = sorted(flown - set(self.order))
            if unknown:
                raise RunFolderError(
                    f"{self.path / EXPERIMENT}: flies transition {unknown[0]:g}, which "
                    f"{SUMMARY} does not list ({self.order})"
                )
        return c

    def _check_time(self, t: np.ndarray) -> None:
        """experiment.csv's time column is the 1 kHz grid from 0, every sample of the tour (a
        log may end early only where the summary records why: a fault, a stopped link)."""
        path = self.path / EXPERIMENT
        n_full = int(round(self.tour_duration_s / SAMPLE_PERIOD))
        k = np.arange(t.size)
        off = np.abs(t - k * SAMPLE_PERIOD)
        if t.size and off.max() > 1e-6:
            bad = int(np.argmax(off > 1e-6))
            raise RunFolderError(
                f"{path}: row {bad + 1} is at t = {t[bad]:.6g} s, not {bad * SAMPLE_PERIOD:.6g} s: "
                f"the log is not the 1 kHz grid from 0 (rows missing or out of order)"
            )
        stopped = self.summary.get("fault") is not None or (self.summary.get("link") or {}).get(
            "stop"
        )
        if t.size > n_full or (t.size < n_full and not stopped):
            raise RunFolderError(
                f"{path}: {t.size} rows, but the {self.tour_duration_s:g} s tour of {SUMMARY} "
                f"has {n_full} samples (and records no fault that ended it early)"
            )

    def figure(self, name: str) -> bytes | None:
        self.verify(name)
        return read_figure(self.path, name)


def open_run(run_dir: Path, warn: Callable[[str], None] | None = None) -> RunRecord:
    """summary.json, params.toml and plant_params.toml of a finished run folder, checked against
    the folder's manifest (`run_manifest`; `warn` gets the line about an older folder without
    one) and cross-checked."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFolderError(
            f"{run_dir}: "
            + ("is a file, not a run folder" if run_dir.exists() else "no such run folder")
        )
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
    elif not is_int(showcase) or showcase not in numbers:
        raise RunFolderError(
            f"{run_dir / SUMMARY}: showcase_transition {showcase!r} is none of its transitions"
        )
    return RunRecord(run_dir, summary, params, plant, int(showcase), manifest)


def _showcase_from_sidecars(run_dir: Path, numbers: list[int]) -> int:
    for n in numbers:
        tr = read_json(run_dir / trajectory_sidecar_name(n))
        tr = tr.get("transition", {}) if isinstance(tr, dict) else {}
        try:
            start, end = equilibrium_by_name(tr["start"]), equilibrium_by_name(tr["end"])
        except (KeyError, TypeError):
            continue
        if not any(start.ups) and all(end.ups):  # as rdip.feedforward.catalogue.showcase
            return n
    return numbers[0]


MAX_TOUR_S = 1e7  # a summary time beyond this (116 days) is no run's


def read_summary(run_dir: Path) -> dict:
    """summary.json; its transitions: objects with a unique integer 'number' >= 1, 'start_s'
    >= 0 (increasing), 'duration_s' > 0 and a boolean 'success'."""
    path = Path(run_dir) / SUMMARY
    summary = read_object(path, "missing (is this a finished run folder?)")
    trs = summary.get("transitions")
    if not trs or not isinstance(trs, list):
        raise RunFolderError(f"{path}: lists no transitions")
    last = -math.inf
    for i, m in enumerate(trs):
        where = f"{path}: transitions[{i}]"
        if not isinstance(m, dict):
            raise RunFolderError(f"{where}: expected an object")
        if not (is_int(m.get("number")) and m["number"] >= 1):
            raise RunFolderError(f"{where}: 'number' must be an integer >= 1")
        start, dur = m.get("start_s"), m.get("duration_s", 1.0)
        if not (is_num(start) and 0 <= start <= MAX_TOUR_S and start > last):
            raise RunFolderError(
                f"{where}: 'start_s' must be a number in [0, {MAX_TOUR_S:g}] s, increasing"
            )
        if not (is_num(dur) and 0 < dur <= MAX_TOUR_S):
            raise RunFolderError(f"{where}: 'duration_s' must be a number in (0, {MAX_TOUR_S:g}] s")
        if not isinstance(m.get("success"), bool):
            raise RunFolderError(f"{where}: 'success' must be true or false")
        last = start
    numbers = [m["number"] for m in trs]
    if len(set(numbers)) != len(numbers):
        raise RunFolderError(f"{path}: a transition number appears twice")
    if "tour_duration_s" in summary:
        end = summary["tour_duration_s"]
        if not (is_num(end) and last < end <= MAX_TOUR_S):
            raise RunFolderError(
                f"{path}: 'tour_duration_s' must be a number in (last start_s, {MAX_TOUR_S:g}] s"
            )
    return summary
