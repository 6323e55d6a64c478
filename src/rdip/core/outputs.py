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
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from rdip.core.errors import OutputError
from rdip.core.fileio import current_umask
from rdip.core.guards import check_output_folder
from rdip.core.marker import write_marker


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
        os.chmod(stage, 0o777 & ~current_umask())  # mkdtemp makes it 0700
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
