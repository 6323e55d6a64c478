"""Output folders staged and swapped in whole.

What `--out` may replace is decided by the guards (rdip.core.guards). `output_folder(out, kind)`
runs the folder guard, then stages the new folder next to `out` and swaps it in with renames
only: at every instant `out` is the old complete folder, absent for an instant, or the new
complete one; an interrupt leaves `out` as it was. On success the folder gets its marker
(rdip.core.marker). Single files are written by `rdip.core.fileio` (a rename; it refuses a link
or a non-regular target as a last defence).
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

from rdip.core.errors import OutputError
from rdip.core.fileio import current_umask
from rdip.core.guards import check_output_folder
from rdip.core.marker import write_marker

STAGE_OWNER = ".rdip-stage.json"  # in a staging folder while it is written: who writes it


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
    On any exception (Ctrl-C, SIGTERM and SIGHUP included: rdip.cli.main turns them into one)
    the stage is removed and `out` is left as it was; a stage left by a process that was
    killed (SIGKILL) is removed by the next write to the same `out` (`sweep_stages`)."""
    out = Path(out)
    check_output_folder(out, kind, force, cache_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    sweep_stages(out)
    try:
        stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    except OSError as e:
        raise OutputError(f"{out}: cannot write next to it ({e.strerror})") from None
    try:
        owner = {"pid": os.getpid(), "host": socket.gethostname(), "out": str(out.resolve())}
        (stage / STAGE_OWNER).write_text(json.dumps(owner))
        yield stage
        (stage / STAGE_OWNER).unlink()
        write_marker(stage, kind, extra)
        os.chmod(stage, 0o777 & ~current_umask())  # mkdtemp makes it 0700
        _swap(stage, out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _swap(stage: Path, out: Path) -> None:
    """`stage` becomes `out` by renames only; an existing `out` is set aside first and put back
    if the second rename fails. A rename that fails is one line naming `out` and why."""
    if not out.exists():
        try:
            os.rename(stage, out)
        except OSError as e:
            raise OutputError(
                f"{out}: cannot be created by renaming the staged folder ({e.strerror})"
            ) from None
        return
    old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".old"))
    try:
        os.rename(out, old / "previous")
    except OSError as e:
        os.rmdir(old)
        raise OutputError(
            f"{out}: cannot be replaced: setting it aside failed ({e.strerror})"
        ) from None
    try:
        os.rename(stage, out)
    except BaseException as e:
        os.rename(old / "previous", out)  # the old folder back in place, then the empty aside
        os.rmdir(old)
        if isinstance(e, OSError):
            raise OutputError(
                f"{out}: cannot be replaced ({e.strerror}); it is unchanged"
            ) from None
        raise
    shutil.rmtree(old, ignore_errors=True)


def sweep_stages(out: Path) -> list[Path]:
    """Remove the staging folders of `out` that a process on this host left when it was killed
    (its pid no longer runs); a stage without an owner rdip can read is left alone. Returns
    the folders removed."""
    removed = []
    host = socket.gethostname()
    for stage in Path(out).parent.glob(f".{glob.escape(Path(out).name)}.*.partial"):
        try:
            owner = json.loads((stage / STAGE_OWNER).read_text())
            pid, where = int(owner["pid"]), owner["host"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if where != host or pid == os.getpid() or _alive(pid):
            continue
        shutil.rmtree(stage, ignore_errors=True)
        removed.append(stage)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, as another user's
        return True
    return True
