"""Folder outputs that are complete or absent, including during the final step.

`rdip.core.fileio.staged_directory` moves the staged files into the target one by one, so a Ctrl-C
between two moves leaves a mixed folder. Here the staged folder replaces the target with
renames only: the target is either the old export, absent for an instant, or the new export.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from rdip.core.errors import RdipError


@contextlib.contextmanager
def replaced_folder(final: Path, is_ours: Callable[[Path], bool]) -> Iterator[Path]:
    """Yield an empty staging folder next to `final`; on success it becomes `final`. An existing
    `final` is replaced only when `is_ours(final)` says it holds an earlier export (or is empty):
    a folder of other files is never removed."""
    final = Path(final)
    if final.exists() and not final.is_dir():
        raise RdipError(f"{final}: exists and is not a folder")
    if final.is_dir() and any(final.iterdir()) and not is_ours(final):
        raise RdipError(
            f"{final}: exists and does not hold an earlier export of this format; "
            "choose a new folder (it would be replaced as a whole)"
        )
    final.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".partial"))
    try:
        yield stage
        os.chmod(stage, 0o755)  # mkdtemp makes it 0700
        if final.exists():
            old = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".old"))
            os.rename(final, old / "previous")
            try:
                os.rename(stage, final)
            except BaseException:
                os.rename(old / "previous", final)
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(stage, final)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
