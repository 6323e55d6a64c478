"""The marker of every folder rdip writes: what wrote it, and the checksum of every file.

Every folder rdip writes (a run folder, a solve folder, a Monte Carlo study, an export folder,
a cache entry) carries `MARKER`, a small JSON file: what wrote it (`kind`), when, with which
version, and the SHA-256 of every other file in it. The checksums let every reader prove that
a folder is what rdip wrote (`verify_folder`); the guards (rdip.core.guards) read it to decide
what `--out` may replace.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

from rdip._version import __version__
from rdip.core.errors import OutputError
from rdip.core.fileio import atomic_write_text

MARKER = ".rdip-output.json"
MARKER_FORMAT = "rdip-output"
MARKER_VERSION = 1


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def listed_files(folder: Path) -> list[str]:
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
    folder = Path(folder)
    listed = listed_files(folder) if names is None else sorted(set(names))
    doc = {
        "format": MARKER_FORMAT,
        "format_version": MARKER_VERSION,
        "kind": kind,
        "written_by": f"rdip {__version__}",
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "files": {name: sha256_file(folder / name) for name in listed},
        **(extra or {}),
    }
    atomic_write_text(folder / MARKER, json.dumps(doc, indent=1) + "\n")
    return doc


def read_marker(folder: Path) -> dict | None:
    """The marker of `folder`, or None when it has none (or an unreadable one)."""
    from rdip.core.fileio import read_input

    try:
        doc = json.loads(read_input(Path(folder) / MARKER, OutputError, "marker").decode())
    except (OutputError, ValueError):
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
