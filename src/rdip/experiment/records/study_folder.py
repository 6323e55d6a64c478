"""Where a study's files go: a folder of its own (staged, complete or absent), or beside the
files of a run folder (each file atomically, the run's report rebuilt by the caller, the
marker extended to list them). The Monte Carlo study and the robustness benchmark both write
through here (rdip.experiment.records.montecarlo, .robustness)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

from rdip.core.errors import OutputError
from rdip.core.guards import check_output_folder
from rdip.core.marker import MARKER, read_marker, verify_folder, write_marker
from rdip.core.outputs import output_folder
from rdip.core.params import Params
from rdip.experiment.records.layout import KIND, REPORT, SUMMARY, RunFolderError, read_params


def is_run_folder(out: Path) -> bool:
    """`out` is a run folder a study is added to (it has summary.json)."""
    return (Path(out) / SUMMARY).is_file()


def check_study_out(
    out: Path,
    params: Params,
    kind: str,
    files: Sequence[str],
    force: bool = False,
    cache_dir=None,
    inputs=(),
) -> None:
    """Refuse, with one line, a study's `--out` rdip must not write, before any flight. A run
    folder (it has summary.json) takes the study beside its files: it must be a real folder,
    unchanged since rdip wrote it (`verify_folder`), of the same parameters, and every study
    file already there (`files`, and the report) must be one rdip wrote (a user's file of that
    name is replaced only with `force`). Anything else is a study folder of its own
    (`check_output_folder`, folder kind `kind`)."""
    out = Path(out)
    if out.is_symlink() or not is_run_folder(out):
        check_output_folder(out, kind, force, cache_dir, inputs)
        return
    if read_marker(out) is None:
        raise OutputError(
            f"{out}: a run folder without the rdip marker {MARKER} (an older rdip wrote it), so "
            "rdip cannot verify it: re-run it, or give the study a folder of its own"
        )
    run_hash = read_params(out).content_hash()
    if run_hash != params.content_hash():
        raise RunFolderError(
            f"{out}: a run folder for parameters {run_hash}; this study is for "
            f"{params.content_hash()}: write it to a folder of its own"
        )
    verify_folder(out, KIND)  # never sign a tampered run folder anew
    listed = read_marker(out)["files"]
    for name in (*files, REPORT):
        path = out / name
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise OutputError(f"{path}: is a link or not a regular file; rdip does not replace it")
        if path.exists() and name not in listed and not force:
            raise OutputError(
                f"{path}: was not written by rdip; adding the study to {out} would overwrite "
                "it: move it away, choose another --out, or pass --force"
            )
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: the run folder is not writable")


def write_study(
    out: Path,
    kind: str,
    files: Sequence[str],
    write: Callable[[Path], None],
    params: Params,
    force: bool = False,
    cache_dir=None,
    rebuild_report: Callable[[Path], None] | None = None,
) -> list[str]:
    """Write a study's `files` with `write(folder)`: into a run folder beside its files (then
    `rebuild_report(folder)` and the marker extended), else into a study folder of its own,
    staged. Returns the names written."""
    out = Path(out)
    check_study_out(out, params, kind, files, force, cache_dir, ())
    if is_run_folder(out) and not out.is_symlink():
        names = [*files] + ([REPORT] if rebuild_report is not None else [])
        listed = set(read_marker(out)["files"])
        write(out)
        if rebuild_report is not None:
            rebuild_report(out)
        write_marker(out, KIND, names=listed | set(names))
        return names
    with output_folder(out, kind, force, cache_dir) as stage:
        write(stage)
    return list(files)
