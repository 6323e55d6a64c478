"""The integrity checks of a run folder (its layout: rdip.experiment.runfolder): `run_manifest`
(the checksums of the folder's marker, kind `KIND`), `verify_run_files` (files against it) and
`check_run_file` (one file read on its own, `rdip identify --params RUN/params.toml`). A changed
file is refused with a RunFolderError naming it, even when it would pass the consistency checks.
`read_robustness` reads and checks the robustness benchmark's robustness.json.

A run folder of an older rdip has no marker: it is read with one warning line (its files cannot
be checked against what rdip wrote; `warn`, default stderr) and with every consistency check
(decided so: refusing would strand every older run, and the consistency checks alone already
refuse a swapped sidecar or an edited row). A marker that is present
but unreadable, or of another kind (a solve or Monte Carlo folder), is refused.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from rdip.core.outputs import MARKER, folder_problems, read_marker
from rdip.core.params import Params
from rdip.experiment.runfolder import (
    KIND,
    PARAMS,
    PLANT_PARAMS,
    SUMMARY,
    RunFolderError,
    _read_object,
)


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


# ---- the robustness benchmark's file -----------------------------------------------------------


def read_robustness(run_dir: Path) -> dict | None:
    """robustness.json (`rdip robustness --out`), or None when the folder holds none. Its
    format, version and the shapes of what the report reads are checked (a RunFolderError
    naming the file); its checksum is not (`rdip robustness` writes it just before it rebuilds
    the report and re-signs the folder)."""
    from rdip.experiment.runfolder import (
        ROBUSTNESS,
        ROBUSTNESS_FORMAT,
        ROBUSTNESS_FORMAT_VERSION,
    )

    path = Path(run_dir) / ROBUSTNESS
    if not path.is_file():
        return None
    doc = _read_object(path)
    if doc.get("format") != ROBUSTNESS_FORMAT or doc.get("format_version") != (
        ROBUSTNESS_FORMAT_VERSION
    ):
        raise RunFolderError(
            f"{path}: not an {ROBUSTNESS_FORMAT} v{ROBUSTNESS_FORMAT_VERSION} file"
        )
    numbers = doc.get("transitions")
    axes = doc.get("axes")
    if not (isinstance(numbers, list) and numbers and isinstance(axes, list) and axes):
        raise RunFolderError(f"{path}: expected non-empty 'transitions' and 'axes' lists")
    for a in axes:
        name = a.get("name") if isinstance(a, dict) else None
        levels = a.get("levels") if name else None
        rates = a.get("success_rate") if name else None
        shaped = (
            isinstance(levels, list)
            and isinstance(rates, list)
            and len(rates) == len(levels)
            and all(isinstance(r, list) and len(r) == len(numbers) for r in rates)
        )
        if not (shaped and _is_score(a.get("score"))):
            raise RunFolderError(
                f"{path}: axis {name!r}: expected 'levels', a score in [0, 1] and a "
                "levels x transitions 'success_rate'"
            )
    if not _is_score(doc.get("score")):
        raise RunFolderError(f"{path}: 'score' must be a number in [0, 1]")
    return doc


def _is_score(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= v <= 1.0
