"""Files in and out. Out, atomically: a reader never sees a half-written file, an interrupted
run leaves none. In, safely (`read_input`, `read_toml`): a user's input is read once, only when
it is a regular file of a bounded size, so a FIFO, a device or an endless stream is refused in
one line instead of blocking or filling the memory.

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
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:  # the folder: read-only, no space, not a folder
        raise OutputError(f"{path}: cannot write it ({e.strerror})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600; outputs get the usual mode
        _refuse_non_regular(path)  # again: it may have appeared while we wrote
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(e, OSError):  # a full disk, a quota: name the file, not the temporary
            raise OutputError(f"{path}: cannot write it ({e.strerror or e})") from None
        raise


MB = 1 << 20
TEXT_LIMIT = 16 * MB  # parameter files, catalogues, designs: a few kB in practice
DATA_LIMIT = 1024 * MB  # recordings, trajectory files, experiment logs (a 65 s tour: 40 MB)


def a(what: str) -> str:
    """`what` with its indefinite article: 'a file', 'an experiment log'."""
    return ("an " if what[:1].lower() in "aeiou" else "a ") + what


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_input(path, error: type[Exception], what: str = "file", limit: int = TEXT_LIMIT):
    """The bytes of the input file `path`, read once: a regular file of at most `limit` bytes.
    A FIFO, a device, a socket or a folder is refused (`error`, one line naming the path and
    what was expected) without waiting on it or reading it whole."""
    if str(path) == "":
        raise error(f"an empty path where {a(what)} was expected")
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as e:
        raise error(f"{path}: cannot read the {what} ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path}: is {_kind(st.st_mode)}, not {a(what)} (a regular file)")
        chunks, total = [], 0
        while True:
            block = os.read(fd, 1 << 20)
            if not block:
                break
            total += len(block)
            if total > limit:
                raise error(f"{path}: larger than {limit // MB} MB, not {a(what)}")
            chunks.append(block)
    except OSError as e:
        raise error(f"{path}: cannot read the {what} ({e.strerror})") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def read_toml(path, error: type[Exception], what: str) -> dict:
    """A TOML input file (`read_input`) as a table: a UTF-8 byte-order mark accepted, an empty
    file and a key given twice named, every failure one line `error` naming the file."""
    import tomllib

    data = read_input(path, error, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise error(
            f"{path}: not UTF-8 text ({e.reason} at byte {e.start}): not {a(what)}"
        ) from None
    if "\x00" in text:
        raise error(f"{path}: contains NUL bytes: not {a(what)} (TOML text)")
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML: {_toml_problem(str(e), text)}") from None
    if not table:
        raise error(f"{path}: is empty (no keys): not {a(what)}")
    return table


def _toml_problem(message: str, text: str) -> str:
    """tomllib's message, with the key named where it only gives a position."""
    import re

    m = re.search(r"\(at line (\d+), column \d+\)", message)
    if m and message.startswith("Cannot overwrite a value"):
        line = text.splitlines()[int(m[1]) - 1] if int(m[1]) <= len(text.splitlines()) else ""
        key = line.split("=", 1)[0].strip()
        return f"the key {key!r} is given twice (line {m[1]})"
    return message


@functools.cache
def current_umask() -> int:
    """The process umask, read once (reading it sets it for an instant: not per file, where
    another thread may be creating files)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
