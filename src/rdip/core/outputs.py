"""What rdip writes, and what it may replace: output folders with a marker and a checksum
manifest, guarded single-file outputs.

Every folder rdip writes (a run folder, a solve folder, a Monte Carlo study, an export folder,
a cache entry) carries `MARKER`, a small JSON file: what wrote it (`kind`), when, with which
version, and the SHA-256 of every other file in it. The marker is what lets `--out` replace a
folder: an existing `--out` folder is replaced only when it is empty or carries the marker of
the same kind and holds exactly the files rdip wrote, unchanged; anything else is refused with
one line unless `force`. Some places are never
replaced, not even with `force`: the current folder, any folder above it, the home folder, the
solve cache (and anything inside it), and a path that is a file or a link. The checksums let
every reader prove that a folder is what rdip wrote (`verify_folder`).

`output_folder(out, kind)` stages the new folder next to `out` and swaps it in with renames only:
at every instant `out` is the old complete folder, absent for an instant, or the new complete
one; an interrupt leaves `out` as it was. `check_output_folder` / `check_output_file` run the
same guards alone, so a command can refuse a bad `--out` before any computing.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import shutil
import stat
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


def write_marker(folder: Path, kind: str, extra: dict | None = None) -> dict:
    """Write the marker of `folder`: writer, time, version and the checksum of every file."""
    from rdip import __version__

    folder = Path(folder)
    doc = {
        "format": MARKER_FORMAT,
        "format_version": MARKER_VERSION,
        "kind": kind,
        "written_by": f"rdip {__version__}",
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "files": {name: sha256_file(folder / name) for name in _files(folder)},
        **(extra or {}),
    }
    tmp = folder / f".{MARKER}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, folder / MARKER)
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


# ---- guards ---------------------------------------------------------------------------------


def _protected(out: Path, cache_dir: Path | None) -> str | None:
    """Why `out` may never be replaced, or None."""
    resolved = out.resolve()
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        return "is the current folder or a folder above it"
    home = Path.home().resolve()
    if resolved == home or resolved in home.parents:
        return "is the home folder or a folder above it"
    if resolved == Path(resolved.anchor):
        return "is a file-system root"
    if cache_dir is not None:
        cache = Path(cache_dir).resolve()
        if resolved == cache or cache in resolved.parents or resolved in cache.parents:
            return f"is the solve cache {cache} or holds it or lies inside it"
    return None


def check_output_folder(
    out: Path, kind: str, force: bool = False, cache_dir: Path | None = None
) -> None:
    """Refuse, with one line, an `--out` folder rdip must not replace (module docstring)."""
    out = Path(out)
    if out.is_symlink():
        raise OutputError(f"{out}: is a symbolic link; give the real folder")
    why = _protected(out, cache_dir)
    if why:
        raise OutputError(f"{out}: {why}; rdip never replaces it, choose a new folder")
    if not out.exists():
        parent = out.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{out}: cannot create it ({parent} is not a writable folder)")
        return
    if not out.is_dir():
        raise OutputError(
            f"{out}: exists and is not a folder; rdip never turns a file into a folder"
        )
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: its parent folder {out.parent} is not writable")
    if force or not any(out.iterdir()):
        return
    marker = read_marker(out)
    if marker is None:
        raise OutputError(
            f"{out}: exists and was not written by rdip (no {MARKER}); it would be replaced as "
            "a whole: choose a new folder, or pass --force to replace it"
        )
    if marker.get("kind") != kind:
        raise OutputError(
            f"{out}: holds an rdip {marker.get('kind')} output, not a {kind}; choose a new "
            "folder, or pass --force to replace it"
        )
    # Replace only what rdip wrote, unchanged: a file added or edited since is the user's.
    added = [name for name in _files(out) if name not in marker["files"]]
    if added:
        raise OutputError(
            f"{out / added[0]}: was added after rdip wrote {out}; replacing the folder would "
            "delete it: move it away, choose a new folder, or pass --force"
        )
    changed = folder_problems(out, kind)
    if changed:
        raise OutputError(
            f"{changed[0]}; replacing the folder would lose that: choose a new folder, or "
            "pass --force"
        )


def check_output_file(out: Path, force: bool = False, protected: Iterable[Path] = ()) -> None:
    """Refuse, with one line, a single-file output rdip must not write: an existing file
    without `force`, a link, anything that is not a regular file, one of the files of a folder
    rdip wrote (a run folder's own files, even with `force`), or one of `protected`."""
    out = Path(out)
    if out.is_symlink():
        raise OutputError(f"{out}: is a symbolic link; rdip never writes through one")
    if out.exists():
        mode = out.stat().st_mode
        if stat.S_ISDIR(mode):
            raise OutputError(f"{out}: is a folder; this output is one file")
        if not stat.S_ISREG(mode):
            raise OutputError(f"{out}: is not a regular file (a device, FIFO or socket)")
        if not force:
            raise OutputError(f"{out}: exists (use --force to overwrite)")
    resolved = out.resolve()
    for p in protected:
        if resolved == Path(p).resolve():
            raise OutputError(f"{out}: is one of the inputs of this command; choose another file")
    marker = read_marker(out.parent)
    if marker is not None and (out.name in marker["files"] or out.name == MARKER):
        raise OutputError(
            f"{out}: is one of the files of the rdip {marker.get('kind')} folder {out.parent} "
            "(checksummed); rdip never overwrites it, write elsewhere"
        )
    parent = out.parent if str(out.parent) else Path(".")
    if parent.exists() and (not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK)):
        raise OutputError(f"{out}: cannot write into {parent}")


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
