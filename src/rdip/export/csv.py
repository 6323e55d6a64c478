"""A folder of CSV files (17 significant digits: exact double round trip) + manifest.json:

transition_KK.csv   k,t,theta,alpha,beta,theta_dot,alpha_dot,beta_dot,int_theta,u,K1..K7
                    one row per control step k = 0..n-1 (t = k dt); u = u*, K = K_k
transitions.csv     flight order: order,number,start,end,start_s,T,n_steps,theta_max,
                    theta_dot_max,u_max,energy, the end state x_end (7 columns)
hold_gains.csv      ep,label,K1..K7 (discrete 1 kHz, what the controller runs),
                    Kc1..Kc7 (continuous LQR, for comparison)
schedule.csv        every phase of the tour: kind,transition,ep,start_s,duration_s,n_steps,
                    u_max,theta_max and its reference x_ref (7 columns; holds: unwrapped
                    equilibrium; transitions: the first state)
manifest.json       sign convention, state order and units, dt, parameter hash, weights
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from rdip.core.fileio import atomic_write_text
from rdip.core.model import STATE_NAMES
from rdip.core.outputs import output_folder
from rdip.export.tables import RunTables

KIND = "export-csv"  # the kind in the folder marker (rdip.core.outputs)
KS = [f"K{i}" for i in range(1, 8)]
TRANSITION_HEADER = ",".join(["k", "t", *STATE_NAMES, "u", *KS])


def _g(v) -> str:
    return repr(float(v))


def transition_csv(tr) -> str:
    buf = io.StringIO()
    k = np.arange(tr.n_steps)
    cols = np.column_stack([k, tr.t, tr.x_ref, tr.u_ref, tr.K])
    fmt = ["%d"] + ["%.17g"] * (cols.shape[1] - 1)
    np.savetxt(buf, cols, fmt=fmt, delimiter=",", header=TRANSITION_HEADER, comments="")
    return buf.getvalue()


def transitions_csv(tables: RunTables) -> str:
    head = [
        "order",
        "number",
        "start",
        "end",
        "start_s",
        "T",
        "n_steps",
        "theta_max",
        "theta_dot_max",
        "u_max",
        "energy",
    ] + [f"{n}_end" for n in STATE_NAMES]
    lines = [",".join(head)]
    for i, tr in enumerate(tables.transitions):
        lim = tr.limits
        row = [str(i + 1), str(tr.number), tr.start, tr.end, _g(tr.start_s), _g(tr.T)]
        row += [str(tr.n_steps), _g(lim["theta_max"]), _g(lim["theta_dot_max"]), _g(lim["u_max"])]
        row += [_g(tr.energy)] + [_g(v) for v in tr.x_end]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def hold_csv(tables: RunTables) -> str:
    lines = [",".join(["ep", "label", *KS] + [f"Kc{i}" for i in range(1, 8)])]
    for h in tables.holds:
        lines.append(",".join([h.name, h.label] + [_g(v) for v in (*h.K_d, *h.K_c)]))
    return "\n".join(lines) + "\n"


def schedule_csv(tables: RunTables) -> str:
    head = ["kind", "transition", "ep", "start_s", "duration_s", "n_steps", "u_max", "theta_max"]
    lines = [",".join(head + [f"{n}_ref" for n in STATE_NAMES])]
    for p in tables.phases:
        row = [p.kind, str(p.transition), p.ep, _g(p.start_s), _g(p.duration_s), str(p.n_steps)]
        row += [_g(p.u_max), _g(p.theta_max)] + [_g(v) for v in p.x_ref]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def write(tables: RunTables, out: Path, force: bool = False) -> None:
    manifest = tables.manifest()
    manifest["files"] = {
        "transition_KK.csv": TRANSITION_HEADER + " (u = u*, K = K_k; row k applies over "
        "[k dt, (k+1) dt))",
        "transitions.csv": "flight order, start times, durations, limits, end states",
        "hold_gains.csv": "hold LQR gain per equilibrium (K discrete 1 kHz; Kc continuous)",
        "schedule.csv": "every hold and transition phase of the tour",
    }
    with output_folder(Path(out), KIND, force) as stage:
        for tr in tables.transitions:
            atomic_write_text(stage / f"transition_{tr.number:02d}.csv", transition_csv(tr))
        atomic_write_text(stage / "transitions.csv", transitions_csv(tables))
        atomic_write_text(stage / "hold_gains.csv", hold_csv(tables))
        atomic_write_text(stage / "schedule.csv", schedule_csv(tables))
        atomic_write_text(stage / "manifest.json", json.dumps(manifest, indent=1) + "\n")
