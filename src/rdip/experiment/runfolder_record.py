"""The checked reading of a run folder (its layout: rdip.experiment.runfolder): `open_run`, its
`RunRecord` and `read_summary` (summary.json), what `rdip export`, the report and `rdip animate`
rely on.

`open_run` checks the folder's marker (rdip.experiment.runfolder_checks) and the SHA-256 of
the files it reads; the `RunRecord` methods `trajectory`, `gains`, `gains_sidecar`, `holds`,
`experiment_columns` and `figure` check the checksums of their files before reading them, and
what they read for consistency: the sidecar's transition number is the file name's and a number
of the summary; the trajectory file is consistent in itself (rdip.feedforward.files: endpoints
against the sidecar's x0 / xT to 1e-8, which are the states of the equilibria it names, rows of
T at the sample rate, CSV = the knots' interpolant, limits, energy); the summary flew it for T;
its verification passed; the gains sidecar is that transition's and the gains have one row per
control step of the trajectory; the hold gains have their shapes; experiment.csv flies only the
summary's transitions; the summary's times are ordered and bounded. Any failure:
RunFolderError naming the file, one line. The robustness study files (`MONTECARLO_FILES`) are
read unchecked by the report: `rdip montecarlo` rewrites them (after verifying the run's files)
just before it rebuilds the report and re-signs the folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.equilibria import equilibrium_by_name
from rdip.core.params import Params
from rdip.experiment.runfolder import (
    EXPERIMENT,
    HOLDS,
    PARAMS,
    PLANT_PARAMS,
    SUMMARY,
    RunFolderError,
    StoredGains,
    StoredHold,
    _is_int,
    _is_num,
    _read_json,
    _read_object,
    gains_continuous_name,
    gains_name,
    gains_sidecar_name,
    read_experiment_columns,
    read_figure,
    read_gains,
    read_gains_sidecar,
    read_holds,
    read_params,
    read_plant_params,
    read_trajectory,
    trajectory_name,
    trajectory_sidecar_name,
)
from rdip.experiment.runfolder_checks import run_manifest, verify_run_files

if TYPE_CHECKING:
    from rdip.feedforward.files import StoredTrajectory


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
