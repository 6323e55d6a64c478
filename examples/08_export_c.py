"""Deploy: export a run's controller as portable C99 (the tables, the estimator, the
supervisor and the law, float, no libm, no allocation), build it with the machine's compiler
and fly the tour with the C controller in the loop instead of the Python one.

    python examples/08_export_c.py [--out DIR]        (needs a C compiler: cc, gcc or clang)
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

import rdip
from rdip.experiment.flight.loop import run_experiment, transition_metrics
from rdip.export import export_run
from rdip.export.c_controller import CController
from rdip.rig.kinds import make_plant
from rdip.rig.plant import get_profile, perturbed_params

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--out", type=Path, default=Path(tempfile.mkdtemp(prefix="rdip_example_")))
out = ap.parse_args().out

plan = rdip.plan()
run = rdip.fly(plan, seed=1)
run.write(out / "run")
export_run(out / "run", "c", out / "c")  # rdip_tables.h/.c + rdip_controller.h/.c
print(
    f"wrote the C controller to {out / 'c'}: {', '.join(sorted(p.name for p in (out / 'c').glob('*.[ch]')))}"
)

profile = get_profile("rig")
rng = np.random.default_rng(1)  # the same rig as the Python run: seed 1
x0 = plan.catalogue.transitions[0].x0
plant = make_plant(
    "builtin", perturbed_params(plan.params, profile.mismatch, rng), profile, x0, rng
)
log = run_experiment(plan.schedule, plant, CController(out / "c"), profile)
metrics = transition_metrics(log, plan.schedule)
ok = sum(m["success"] for m in metrics)
worst = max(m["last_second_max_error_rad"] for m in metrics)
worst_py = max(m["last_second_max_error_rad"] for m in run.metrics)
print(
    f"the C controller (float32) in the loop: {ok}/{len(plan.catalogue)} transitions; largest "
    f"pendulum error over a judged last second {worst:.4f} rad (Python's: {worst_py:.4f} rad)"
)
