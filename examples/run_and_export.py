"""Fly a short tour (EP0 -> EP3 -> EP0, the paper's transitions 11 and 12) on the simulated
rig, write its run folder and report, then export the controller tables in every format.

    python examples/run_and_export.py [--out DIR] [--run EXISTING_RUN_FOLDER]

With --run, an existing run folder (e.g. from `rdip run --out DIR`) is exported instead.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from rdip.core.params import Params
from rdip.design import load_design
from rdip.experiment.tour import run as runner
from rdip.experiment.report.page import write_report
from rdip.export import export_run
from rdip.feedforward.catalogue import Catalogue, load_catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import get_profile


def fly_short_tour(run_dir: Path) -> None:
    cat = load_catalogue()
    tour = Catalogue("EP0-EP3-EP0", (cat.get(11), cat.get(12)), "examples/run_and_export.py")
    res = runner.run_tour(
        Params(),
        tour,
        get_profile("rig"),
        seed=1,
        settings=SolverSettings(explore=("hermite-simpson",), starts=0),
        cache_dir=None,
        workers=1,
        continuous_gains=False,
        progress=lambda m: None,
        design=load_design(),  # the default (adaptive): the C export carries its tables
    )
    runner.write_run(run_dir, res)
    ok = sum(m["success"] for m in res.metrics)
    print(f"flew {len(res.metrics)} transitions, {ok} succeeded; run folder {run_dir}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: a temp dir)")
    ap.add_argument("--run", type=Path, default=None, help="export this run folder instead")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="rdip_example_"))

    run_dir = args.run
    if run_dir is None:
        run_dir = out / "run"
        fly_short_tour(run_dir)
    if not (run_dir / "report.html").exists():
        write_report(run_dir, out / "report.html")
        print(f"wrote {out / 'report.html'}")

    for fmt, name in (("mat", "rdip.mat"), ("npz", "rdip.npz"), ("csv", "csv"), ("c", "c")):
        tables = export_run(run_dir, fmt, out / name)
        print(f"exported {fmt:>3} -> {out / name}")

    with np.load(out / "rdip.npz") as z:
        first = int(z["order"][0])
        K0 = z[f"t{first:02d}_K"][0]
    print(
        f"transition {first}: {tables.transition(first).n_steps} steps at "
        f"{1 / tables.dt:g} Hz; K at t = 0: {np.array2string(K0, precision=2)}; "
        f"parameters {tables.params_hash}"
    )


if __name__ == "__main__":
    main()
