"""MATLAB file (SciPy `savemat`, MATLAB 5 format, compressed), laid out for Simulink:

  rdip                 struct: params_hash, sign_convention, state_names (cell), state_units,
                       dt, order (column of transition numbers in flight order), start_s, T,
                       n_steps (columns), hold.EP0..EP3 (K 1x7 discrete, K_c 1x7, x_ep 1x7,
                       label), schedule (columns: kind, transition, ep, start_s, duration_s,
                       n_steps, u_max, theta_max; x_ref n_ph x 7), tracking_Q/R, hold_Q/R, notes
  tr01, tr02, ...      one struct per transition: number, from, to, start_s, T, n_steps, dt,
                       time (n x 1) [s], x_ref (n x 7), u_ref (n x 1), K (n x 7) rows = time
                       steps, x_end (1 x 7), K_hold_end (1 x 7, the target's hold gain),
                       theta_max, theta_dot_max, u_max, sign_convention

Everything is double; `[tr.time, tr.u_ref]` is a From Workspace matrix as it stands.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from scipy.io import savemat

from rdip.core.fileio import atomic_write_bytes
from rdip.core.guards import check_output_file
from rdip.export.tables import RunTables, TransitionTable


def _cell(items) -> np.ndarray:
    a = np.empty((len(items), 1), dtype=object)
    for i, s in enumerate(items):
        a[i, 0] = s
    return a


def _col(values) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(-1, 1)


def _row(values) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(1, -1)


def _optional(v) -> np.ndarray:
    return np.zeros((0, 0)) if v is None else _row(v)


def transition_struct(tr: TransitionTable, tables: RunTables) -> dict:
    lim = tr.limits
    return {
        "number": float(tr.number),
        "from": tr.start,
        "to": tr.end,
        "start_s": tr.start_s,
        "T": tr.T,
        "n_steps": float(tr.n_steps),
        "dt": tables.dt,
        "time": _col(tr.t),
        "x_ref": np.asarray(tr.x_ref, dtype=float),
        "u_ref": _col(tr.u_ref),
        "K": np.asarray(tr.K, dtype=float),
        "x_end": _row(tr.x_end),
        "K_hold_end": _row(tables.hold(tr.end).K_d),
        "theta_max": float(lim["theta_max"]),
        "theta_dot_max": float(lim["theta_dot_max"]),
        "u_max": float(lim["u_max"]),
        "alpha_bounds": _optional(lim.get("alpha_bounds")),
        "beta_bounds": _optional(lim.get("beta_bounds")),
        "alpha_dot_max": _optional(lim.get("alpha_dot_max")),
        "beta_dot_max": _optional(lim.get("beta_dot_max")),
        "sign_convention": "u = u_ref - K*(x - x_ref)",
    }


def variables(tables: RunTables) -> dict:
    man = tables.manifest()
    trs = tables.transitions
    ph = tables.phases
    rdip = {
        "params_hash": tables.params_hash,
        "exported_by": man["exported_by"],
        "run_rdip_version": tables.run_rdip_version,
        "sign_convention": "u = u_ref - K*(x - x_ref)   (" + man["sign_convention"] + ")",
        "state_names": _cell(man["state_order"]),
        "state_units": _cell(man["state_units"]),
        "dt": tables.dt,
        "order": _col(tables.order),
        "start_s": _col([tr.start_s for tr in trs]),
        "T": _col([tr.T for tr in trs]),
        "n_steps": _col([tr.n_steps for tr in trs]),
        "hold": {
            h.name: {"K": _row(h.K_d), "K_c": _row(h.K_c), "x_ep": _row(h.x_ep), "label": h.label}
            for h in tables.holds
        },
        "schedule": {
            "kind": _cell([p.kind for p in ph]),
            "transition": _col([p.transition for p in ph]),
            "ep": _cell([p.ep for p in ph]),
            "start_s": _col([p.start_s for p in ph]),
            "duration_s": _col([p.duration_s for p in ph]),
            "n_steps": _col([p.n_steps for p in ph]),
            "u_max": _col([p.u_max for p in ph]),
            "theta_max": _col([p.theta_max for p in ph]),
            "x_ref": np.array([p.x_ref for p in ph], dtype=float),
        },
        "tracking_Q": tables.tracking_Q,
        "tracking_R": tables.tracking_R,
        "hold_Q": np.diag(man["hold_Q_diag"]),
        "hold_R": np.atleast_2d(man["hold_R"]),
        "notes": _cell([man["sampling"], man["angle_errors"], man["integral_state"], man["input"]]),
    }
    out = {"rdip": rdip}
    for tr in trs:
        out[f"tr{tr.number:02d}"] = transition_struct(tr, tables)
    return out


def write(tables: RunTables, out: Path, force: bool = False) -> None:
    check_output_file(Path(out), force)
    buf = io.BytesIO()
    savemat(buf, variables(tables), do_compression=True, oned_as="column")
    atomic_write_bytes(Path(out), buf.getvalue())
