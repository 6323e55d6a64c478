"""Solve one transition by direct collocation, save it as a trajectory file and plot it.

    python examples/solve_transition.py [--transition 11] [--out DIR]

Transition 11 (EP0 -> EP3, the paper's Figure 8) from one straight-line start with
Hermite-Simpson collocation and IPOPT; the independent verification re-integrates the model.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from rdip.core.params import Params
from rdip.feedforward.cache import cache_key
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.files import build_sidecar, read_trajectory, write_trajectory
from rdip.feedforward.pipeline import SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.viz.feedforward import figure_states, save_figure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--transition", type=int, default=11)
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: a temp dir)")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="rdip_example_"))

    params = Params()  # the paper's rig (the paper's Table 1)
    tr = load_catalogue().get(args.transition)
    settings = SolverSettings(explore=("hermite-simpson",), starts=0)  # one start: quick
    result = solve_transition(TransitionProblem(tr, params), settings)
    v = result.verification
    print(
        f"transition {tr.label}: T = {tr.T} s, J = {result.cost:.2f} rad^2/s^3, "
        f"N = {result.trajectory.n_segments}, verified = {v.passed}, "
        f"max angle error over a knot interval {v.dynamics_error_angles:.1e} rad"
    )
    print("limit use [%]: " + ", ".join(f"{k} {u:.0f}" for k, u in v.limit_use.items()))

    sidecar = build_sidecar(result, settings.as_dict(), cache_key(params, tr, settings.as_dict()))
    write_trajectory(out, tr.number, result.sampled, sidecar)  # transition_KK.csv + .json
    stored = read_trajectory(out / f"transition_{tr.number:02d}.csv", params, tr)
    save_figure(figure_states(stored), out / "states.png")
    print(f"wrote {out}/transition_{tr.number:02d}.csv, .json and states.png")


if __name__ == "__main__":
    main()
