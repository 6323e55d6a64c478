"""Export a run folder for deployment: everything a real-time controller needs at the control
rate (x*, u*, K(t) per transition, the hold LQR gain of each equilibrium, the schedule, the
limits, the sign convention `u = u* - K (x - x*)` and the parameter hash).

One module per format, each with `write(tables, out)`; `tables.load_run_folder` reads the run
folder once (through rdip.experiment.runfolder, the owner of its layout) into `RunTables`. Every output is complete or absent: single files go through an atomic rename,
folders (csv, c) are staged and renamed into place (`rdip.export._folder`). docs/deployment.md
shows how to use the MATLAB file and the C tables.

  mat   one .mat file (SciPy savemat, MATLAB 5 format): struct `rdip` + one struct per
        transition `trKK` with time vectors as columns
  c     folder with rdip_tables.h + rdip_tables.c (C99, static const float tables, lookup)
  csv   folder of CSV files + manifest.json
  npz   one NumPy .npz archive (no pickled objects)
"""

from __future__ import annotations

from pathlib import Path

from rdip.core.errors import RdipError, choose
from rdip.export import c, csv, mat, npz
from rdip.export.tables import RunFolderError, RunTables, load_run_folder

WRITERS = {"mat": mat.write, "c": c.write, "csv": csv.write, "npz": npz.write}

__all__ = ["WRITERS", "RunFolderError", "RunTables", "export_run", "load_run_folder"]


def export_run(run_dir: Path, fmt: str, out: Path, force: bool = False) -> RunTables:
    """Read `run_dir` and write it as `fmt` to `out` (a file for mat/npz, a folder for c/csv);
    an existing `out` is replaced only as `rdip.core.outputs` allows (or with `force`)."""
    writer = choose(WRITERS, fmt, "export format")
    out = Path(out)
    tables = load_run_folder(Path(run_dir))
    single_file = fmt in ("mat", "npz")
    if single_file and out.is_dir():
        raise RdipError(f"{out}: is a folder; the {fmt} export is one file")
    if not single_file and out.exists() and not out.is_dir():
        raise RdipError(f"{out}: exists and is not a folder; the {fmt} export is a folder")
    writer(tables, out, force)
    return tables
