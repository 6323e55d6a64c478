"""NumPy archive: `np.load(path)` (no pickle). Keys, KK = transition number with two digits:

manifest_json                 the manifest (JSON text: sign convention, state order, hash, ...)
order (n_tr,)                 transition numbers in flight order
start_s, T (n_tr,) [s]; n_steps (n_tr,); limits (n_tr, 3) [theta_max, theta_dot_max, u_max]
tKK_t (n,), tKK_x_ref (n, 7), tKK_u_ref (n,), tKK_K (n, 7), tKK_x_end (7,)
hold_names (4,), hold_x (4, 7), hold_K (4, 7) discrete 1 kHz, hold_K_c (4, 7) continuous
phase_kind, phase_ep (n_ph,) str; phase_transition, phase_n_steps (n_ph,) int;
phase_start_s, phase_duration_s, phase_u_max, phase_theta_max (n_ph,); phase_x_ref (n_ph, 7)
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from rdip.core.fileio import atomic_write_bytes
from rdip.core.guards import check_output_file
from rdip.export.tables import RunTables


def arrays(tables: RunTables) -> dict[str, np.ndarray]:
    trs = tables.transitions
    out = {
        "manifest_json": np.array(json.dumps(tables.manifest())),
        "order": np.array(tables.order, dtype=np.int64),
        "start_s": np.array([tr.start_s for tr in trs]),
        "T": np.array([tr.T for tr in trs]),
        "n_steps": np.array([tr.n_steps for tr in trs], dtype=np.int64),
        "limits": np.array(
            [[tr.limits["theta_max"], tr.limits["theta_dot_max"], tr.limits["u_max"]] for tr in trs]
        ),
        "hold_names": np.array([h.name for h in tables.holds]),
        "hold_x": np.array([h.x_ep for h in tables.holds]),
        "hold_K": np.array([h.K_d for h in tables.holds]),
        "hold_K_c": np.array([h.K_c for h in tables.holds]),
    }
    for tr in trs:
        p = f"t{tr.number:02d}_"
        out.update(
            {
                p + "t": tr.t,
                p + "x_ref": tr.x_ref,
                p + "u_ref": tr.u_ref,
                p + "K": tr.K,
                p + "x_end": tr.x_end,
            }
        )
    ph = tables.phases
    out.update(
        {
            "phase_kind": np.array([p.kind for p in ph]),
            "phase_ep": np.array([p.ep for p in ph]),
            "phase_transition": np.array([p.transition for p in ph], dtype=np.int64),
            "phase_n_steps": np.array([p.n_steps for p in ph], dtype=np.int64),
            "phase_start_s": np.array([p.start_s for p in ph]),
            "phase_duration_s": np.array([p.duration_s for p in ph]),
            "phase_u_max": np.array([p.u_max for p in ph]),
            "phase_theta_max": np.array([p.theta_max for p in ph]),
            "phase_x_ref": np.array([p.x_ref for p in ph]),
        }
    )
    return out


def write(tables: RunTables, out: Path, force: bool = False) -> None:
    check_output_file(Path(out), force)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays(tables))
    atomic_write_bytes(Path(out), buf.getvalue())
