"""Atomic file output: a reader never sees a half-written file, an interrupted run leaves none.

The target is replaced by a rename, never written into; a symbolic link, a folder or anything
else that is not a regular file (a FIFO, a device) is never replaced: the last line of defence
behind the one-line guards of `rdip.core.guards.check_output_file`. Folders are staged and
swapped in by `rdip.core.outputs.output_folder`."""

from __future__ import annotations

import contextlib
import functools
import os
import stat
import tempfile
from pathlib import Path

from rdip.core.errors import OutputError


def atomic_write_text(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file in the same folder and an atomic rename."""
    atomic_write_bytes(path, text.encode())


def _refuse_non_regular(path: Path) -> None:
    """Raise OutputError when `path` exists and is a link or not a regular file."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISREG(mode):
        return
    what = "a symbolic link" if stat.S_ISLNK(mode) else "not a regular file"
    raise OutputError(f"{path}: is {what}; rdip replaces only regular files")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and an atomic rename;
    refuses (OutputError) to replace a link or anything that is not a regular file."""
    path = Path(path)
    _refuse_non_regular(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600; outputs get the usual mode
        _refuse_non_regular(path)  # again: it may have appeared while we wrote
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@functools.cache
def current_umask() -> int:
    """The process umask, read once (reading it sets it for an instant: not per file, where
    another thread may be creating files)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
