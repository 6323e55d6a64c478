"""Export a run folder for deployment: everything a real-time controller needs at the control
rate (x*, u*, K(t) per transition, the hold LQR gain of each equilibrium, the schedule, the
limits, the sign convention `u = u* - K (x - x*)` and the parameter hash).

One module per format, each with `write(tables, out)`; `tables.load_run_folder` reads the run
folder once (through rdip.experiment.records, the owner of its layout) into `RunTables`.
Every output is complete or absent: single files go through an atomic rename, folders (csv, c)
are staged and renamed into place (`rdip.core.outputs.output_folder`); what `out` may replace
is checked before the run folder is read (`check_output`; the rules: rdip.core.outputs).
docs/reference/deployment.md shows how to use the MATLAB file and the C tables.

  mat   one .mat file (SciPy savemat, MATLAB 5 format): struct `rdip` + one struct per
        transition `trKK` with time vectors as columns
  c     folder with rdip_tables.h + rdip_tables.c (C99, static const float tables, lookup)
  csv   folder of CSV files + manifest.json
  npz   one NumPy .npz archive (no pickled objects)
"""

from __future__ import annotations

from pathlib import Path

from rdip.core.errors import choose
from rdip.core.guards import check_output_file, check_output_folder
from rdip.export import c, csv, mat, npz
from rdip.export.tables import RunFolderError, RunTables, load_run_folder

WRITERS = {"mat": mat.write, "c": c.write, "csv": csv.write, "npz": npz.write}
FOLDER_KINDS = {"c": c.KIND, "csv": csv.KIND}  # the folder formats and their marker kinds

__all__ = [
    "WRITERS",
    "RunFolderError",
    "RunTables",
    "check_output",
    "export_run",
    "load_run_folder",
]


def check_output(
    fmt: str, out: Path, force: bool = False, run_dir: Path | None = None, cache_dir=None
) -> None:
    """Refuse, with one line, an export `out` rdip must not write (rdip.core.outputs): a file
    for mat/npz, a folder for c/csv; never the run folder `run_dir` read, inside it or (a folder)
    holding it, never in the solve cache(s) `cache_dir`."""
    choose(WRITERS, fmt, "export format")
    inputs = () if run_dir is None else (run_dir,)
    if fmt in FOLDER_KINDS:
        check_output_folder(Path(out), FOLDER_KINDS[fmt], force, cache_dir, inputs)
    else:
        check_output_file(Path(out), force, inputs, cache_dir)


def export_run(
    run_dir: Path, fmt: str, out: Path, force: bool = False, cache_dir=None
) -> RunTables:
    """Read `run_dir` and write it as `fmt` to `out` (a file for mat/npz, a folder for c/csv);
    `out` is checked first (`check_output`), before the run folder is read."""
    writer = choose(WRITERS, fmt, "export format")
    out = Path(out)
    check_output(fmt, out, force, Path(run_dir), cache_dir)
    tables = load_run_folder(Path(run_dir))
    writer(tables, out, force)
    return tables
