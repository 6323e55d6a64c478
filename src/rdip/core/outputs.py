"""What rdip writes: output folders with a marker and a checksum manifest, staged and swapped in
whole.

Every folder rdip writes (a run folder, a solve folder, a Monte Carlo study, an export folder,
a cache entry) carries `MARKER`, a small JSON file: what wrote it (`kind`), when, with which
version, and the SHA-256 of every other file in it. The checksums let every reader prove that
a folder is what rdip wrote (`verify_folder`).

What `--out` may replace is decided by the guards `check_output_folder` and
`check_output_file` (rdip.core.output_guards, re-exported here). `output_folder(out, kind)`
runs the folder guard, then stages the new folder next to `out` and swaps it in with renames
only: at every instant `out` is the old complete folder, absent for an instant, or the new
complete one; an interrupt leaves `out` as it was. Single files are written by
`rdip.core.fileio` (a rename; it refuses a link or a non-regular target as a last defence).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from rdip.core.errors import RdipError

MARKER = ".rdip-output.json"
MARKER_FORMAT = "rdip-output"
MARKER_VERSION = 1


class OutputError(RdipError):
    """An output location rdip must not write to, or a folder whose files are not what rdip
    wrote (missing, changed, unexpected)."""


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _files(folder: Path) -> list[str]:
    """Relative paths of the regular files below `folder`, the marker excluded, sorted."""
    out = []
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink() and p.name != MARKER:
            out.append(p.relative_to(folder).as_posix())
    return out


def write_marker(
    folder: Path, kind: str, extra: dict | None = None, names: Iterable[str] | None = None
) -> dict:
    """Write the marker of `folder`: writer, time, version and the checksum of every file (of
    `names` only, when given: the files rdip wrote there, so that a user's file beside them is
    never signed as rdip's)."""
    from rdip import __version__

    folder = Path(folder)
    listed = _files(folder) if names is None else sorted(set(names))
    doc = {
        "format": MARKER_FORMAT,
        "format_version": MARKER_VERSION,
        "kind": kind,
        "written_by": f"rdip {__version__}",
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "files": {name: sha256_file(folder / name) for name in listed},
        **(extra or {}),
    }
    from rdip.core.fileio import atomic_write_text

    atomic_write_text(folder / MARKER, json.dumps(doc, indent=1) + "\n")
    return doc


def read_marker(folder: Path) -> dict | None:
    """The marker of `folder`, or None when it has none (or an unreadable one)."""
    try:
        doc = json.loads((Path(folder) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MARKER_FORMAT:
        return None
    if not isinstance(doc.get("files"), dict):
        return None
    return doc


def folder_problems(folder: Path, kind: str | None = None, names: Iterable[str] | None = None):
    """Why `folder` is not what rdip wrote: a list of one-line reasons, empty when it is.
    Checks the marker (and its kind), and the checksum of every listed file (of `names`
    only, when given; every listed file must exist)."""
    folder = Path(folder)
    marker = read_marker(folder)
    if marker is None:
        return [f"{folder}: no rdip marker ({MARKER}); it was not written by this rdip"]
    if kind is not None and marker.get("kind") != kind:
        return [f"{folder}: written as {marker.get('kind')!r}, expected {kind!r}"]
    listed = marker["files"]
    problems = []
    for name in listed if names is None else names:
        path = folder / name
        if name not in listed:
            problems.append(f"{path}: not in the folder's checksum manifest")
        elif not path.is_file():
            problems.append(f"{path}: missing (listed in the folder's checksum manifest)")
        elif sha256_file(path) != listed[name]:
            problems.append(f"{path}: changed since rdip wrote it (checksum mismatch)")
    return problems


def verify_folder(folder: Path, kind: str | None = None, names: Iterable[str] | None = None):
    """Raise OutputError naming the first file that is not what rdip wrote."""
    problems = folder_problems(folder, kind, names)
    if problems:
        raise OutputError(
            problems[0] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else "")
        )


# ---- the staged folder ----------------------------------------------------------------------


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def output_folder(
    out: Path,
    kind: str,
    force: bool = False,
    cache_dir: Path | None = None,
    extra: dict | None = None,
) -> Iterator[Path]:
    """Yield an empty staging folder next to `out`; on success it gets its marker (with
    `extra` facts) and becomes `out` by renames only. Refuses `out` as `check_output_folder`.
    On any exception (Ctrl-C included) the stage is removed and `out` is left as it was."""
    out = Path(out)
    check_output_folder(out, kind, force, cache_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    except OSError as e:
        raise OutputError(f"{out}: cannot write next to it ({e.strerror})") from None
    try:
        yield stage
        write_marker(stage, kind, extra)
        os.chmod(stage, 0o777 & ~_umask())  # mkdtemp makes it 0700
        if out.exists():
            old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".old"))
            os.rename(out, old / "previous")
            try:
                os.rename(stage, out)
            except BaseException:
                os.rename(old / "previous", out)
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


# The guards live in rdip.core.output_guards; re-exported here, where many modules import them
# (at the end: output_guards imports this module's markers).
from rdip.core.output_guards import check_output_file, check_output_folder  # noqa: E402, F401
