"""The controller's part of the C export: in `rdip_tables.h` the phase table type, the
controller's settings and the supervisor's constants (their declarations and values:
rdip.export.c_interface, float build); in `rdip_tables.c` the estimator tables (Ad, Bd, L per
transition step and per hold; an adaptive transition's G rows, K_c, L_c), the phase table and
its lookups. Tables from `rdip.export.estimator` (the Python controller's schedule, rebuilt
from the run folder).
"""

from __future__ import annotations

import ctypes
import dataclasses
import types

import numpy as np

from rdip.core.cdecl import c_defines, f32
from rdip.core.cdecl import literals as _literals
from rdip.export.c_interface import FLOAT as FLOAT_STRUCTS
from rdip.export.c_interface import (
    PHASE_KINDS,
    TOUR_DEFINES,
    controller_defines,
    tables_types,
)
from rdip.export.estimator import EstimatorTables
from rdip.export.tables import RunTables
from rdip.feedback.estimator import NE

FLOAT = 4  # bytes
LAW_FLOATS = 15  # x_ref 7, u_ref 1, K 7 per transition step
EST_FLOATS = 49 + 7 + 6 * 3  # Ad, Bd, L per step
# Rows 0, 3, 6 of Ad and Bd (theta, theta_dot, the integral: theta_ddot = u, int' = theta) and
# column 6 of Ad are the same at every step: rows 1, 2, 4, 5 of Ad (cols 0-5) and of Bd vary.
VARYING_AD_BD = 4 * 6 + 4


def adaptive_floats(nd: int, g_rows: int) -> int:
    """Floats per transition step of the adaptive tables: G's stored rows, K_c, L_c."""
    return g_rows * nd + nd + nd * 3


def sizes(tables: RunTables, est: EstimatorTables) -> dict[str, int]:
    """Read-only data [bytes] by part (what the header states)."""
    n = est.transition_steps
    n_eq = len(tables.holds)
    phase_struct = ctypes.sizeof(FLOAT_STRUCTS["rdip_phase_t"])  # on this host (pointers: 8 bytes)
    adaptive_struct = ctypes.sizeof(FLOAT_STRUCTS["rdip_adaptive_t"])
    g = len(est.g_rows)
    ad = [p for p in est.schedule.phases if p.adaptive is not None]
    return {
        "steps": n,
        "law": n * LAW_FLOATS * FLOAT,
        "estimator": n * EST_FLOATS * FLOAT,
        "estimator_varying": n * (VARYING_AD_BD + NE * 3) * FLOAT,
        "adaptive": sum(p.n * adaptive_floats(p.adaptive.n_dir, g) for p in ad) * FLOAT,
        "holds": n_eq * (2 * 7 + EST_FLOATS) * FLOAT,
        "phases": len(est.schedule.phases) * (phase_struct + 7 * FLOAT) + len(ad) * adaptive_struct,
    }


def _brace(lits: np.ndarray) -> str:
    """A fully braced C initializer (-Wmissing-braces) of an array of literals."""
    if lits.ndim == 1:
        return "{" + ", ".join(lits.tolist()) + "}"
    return "{" + ", ".join(_brace(r) for r in lits) + "}"


def _block(a: np.ndarray) -> str:
    a = np.asarray(a)
    return _brace(np.array(_literals(a), dtype=object).reshape(a.shape))


def _rows(a: np.ndarray) -> str:
    """One braced initializer per leading index, a line each."""
    a = np.asarray(a)
    lits = np.array(_literals(a), dtype=object).reshape(a.shape)
    return ",\n".join(_brace(r) for r in lits)


def header_part(tables: RunTables, est: EstimatorTables) -> str:
    sz = sizes(tables, est)
    mb = 1e6
    nd, g = est.n_dir, len(est.g_rows)
    ad_line = (
        f"\n *   adaptive G, K_c, L_c     {adaptive_floats(nd, g)} floats/step: "
        f"{sz['adaptive']} bytes ({sz['adaptive'] / mb:.2f} MB)"
        if nd
        else ""
    )
    return f"""
/* ---- The controller's tables (rdip_controller.h runs them; docs/reference/deployment.md) -----------
 * Every phase of the tour as rdip.feedback.schedule builds it for the Python controller
 * (rebuilt from the run's trajectories, parameters and measurement model; its gains checked
 * against the run's): hold, transition, hold, ... Phase i covers tour steps [start, start + n);
 * its tables have `rows` rows (n for a transition, 1 for a hold: the same every step), and
 * local step j uses row min(j, rows - 1):
 *   x_ref, u_ref, K     the law (a transition's rows are rdip_lookup's; with the design's
 *                       drive_lag its u_ref is the controller's u* + drive_lag d(u*)/dt, the
 *                       tables rdip_tKK_uc, and rdip_lookup keeps the run's u*)
 *   Ad (7 x 7), Bd (7)  the ZOH model of the step on the error dx = x - x_ref:
 *                       dx+ = Ad dx + Bd (u - u_ref)
 *   L (6 x 3)           the Kalman update of the 6 estimated states (angles, rates) by the
 *                       innovation of the three angles: dx += L (y - x_ref - dx)[0..2]
 *   adaptive            a transition's parameter-error tables (rdip_adaptive_t; NULL: none,
 *                       every hold; docs/reference/deployment.md): the filter also estimates c (n_dir),
 *                       the rig's parameter errors along n_dir directions [relative, 1 = 100 %]
{_ADAPTIVE_DOC}
 * Read-only data (4-byte floats) for {sz["steps"]} transition steps:
 *   law x_ref, u_ref, K      {LAW_FLOATS} floats/step: {sz["law"]} bytes ({sz["law"] / mb:.2f} MB)
 *   estimator Ad, Bd, L      {EST_FLOATS} floats/step: {sz["estimator"]} bytes ({sz["estimator"] / mb:.2f} MB){ad_line}
 *   holds, phases            {sz["holds"] + sz["phases"]} bytes
 * Little flash: -DRDIP_NO_ESTIMATOR drops the estimator tables (holds' and transitions', the
 * adaptive ones too; the phase table's Ad, Bd, L, adaptive are then NULL and
 * rdip_controller.c refuses to compile: bring an estimator of your own to rdip_control). Of Ad and Bd only rows 1, 2, 4, 5 (columns 0-5 of Ad)
 * vary: rows 0, 3, 6 (theta, theta_dot, the integral: theta_ddot = u) and column 6 of Ad are
 * the same at every step; a port that rebuilds them would store {VARYING_AD_BD + NE * 3} floats per step
 * ({sz["estimator_varying"]} bytes) instead of {EST_FLOATS}. The controller here reads the full tables.
 */
{_defines(tables, est)}

{tables_types("float")}
"""


def _defines(tables: RunTables, est: EstimatorTables) -> str:
    """The #define lines: the tour, the controller's settings (as `rdip run` flew it:
    TransitionController's, the profile's delay), the supervisor's constants."""
    tour = {
        "RDIP_DT_EXACT": repr(tables.dt),
        "RDIP_N_PHASES": len(est.schedule.phases),
        "RDIP_N_TOUR_STEPS": est.schedule.n_steps,
        "RDIP_ADAPTIVE": int(est.n_dir > 0),
        "RDIP_QUANTISED": int(est.quantised),
        "RDIP_NOISE_STD": est.noise_std,
    }
    ctl = types.SimpleNamespace(
        **dataclasses.asdict(est.settings),
        latency_max=est.schedule.latency_max,
        latency_offset=est.schedule.latency_offset,
    )
    return (
        c_defines(TOUR_DEFINES, "float", tour)
        + "\n\n"
        + controller_defines("float", ctl, max(est.n_dir, 1))
    )


def source_part(tables: RunTables, est: EstimatorTables) -> str:
    parts = ["#ifndef RDIP_NO_ESTIMATOR"]
    led = []  # the controller's u_ref where it is not the run's u*: the law's, kept always
    rows_g = list(est.g_rows)
    if est.n_dir and rows_g:
        parts.append(
            f"static const int32_t rdip_g_row[{len(rows_g)}] = {{{', '.join(map(str, rows_g))}}};"
            " /* the states of G's stored rows */"
        )
    for ph in est.schedule.phases:
        if ph.kind != "transition":
            continue
        p, n = f"rdip_t{ph.transition:02d}", ph.n
        if _led(ph, tables):
            led.append(
                f"static const float {p}_uc[{n}] = {{\n    {', '.join(_literals(ph.u_ref[:n]))}\n}};"
                " /* the controller's u_ref: u* + drive_lag d(u*)/dt */"
            )
        parts += [
            f"/* transition {ph.transition}: the estimator, {n} steps */",
            f"static const float {p}_Ad[{n}][RDIP_NX][RDIP_NX] = {{\n{_rows(ph.Ad)}\n}};",
            f"static const float {p}_Bd[{n}][RDIP_NX] = {{\n{_rows(ph.Bd)}\n}};",
            f"static const float {p}_L[{n}][RDIP_NE][3] = {{\n{_rows(ph.L)}\n}};",
        ]
        if ph.adaptive is not None:
            parts += _adaptive_tables(p, ph, rows_g)
    n_eq = len(tables.holds)
    zero = (np.zeros((7, 7)), np.zeros(7), np.zeros((NE, 3)))
    hold = [est.holds.get(i, zero) for i in range(n_eq)]
    unused = [tables.holds[i].name for i in range(n_eq) if i not in est.holds]
    parts += [
        "/* the estimator of the hold at each equilibrium (index = EP number)"
        + (f"; {', '.join(unused)}: not held in this tour, zeros" if unused else "")
        + " */",
        "static const float rdip_hold_Ad[RDIP_N_EQUILIBRIA][RDIP_NX][RDIP_NX] = {\n"
        + _rows(np.array([h[0] for h in hold]))
        + "\n};",
        "static const float rdip_hold_Bd[RDIP_N_EQUILIBRIA][RDIP_NX] = {\n"
        + _rows(np.array([h[1] for h in hold]))
        + "\n};",
        "static const float rdip_hold_L[RDIP_N_EQUILIBRIA][RDIP_NE][3] = {\n"
        + _rows(np.array([h[2] for h in hold]))
        + "\n};",
        "#define RDIP_EST(tables) tables",
        "#else",
        "#define RDIP_EST(tables) 0",
        "#endif /* RDIP_NO_ESTIMATOR */",
        "",
        "static const float rdip_u_zero[1] = {0.0f};",
        *led,
    ]
    rows = []
    for i, ph in enumerate(est.schedule.phases):
        ep = ph.equilibrium.index
        head = (
            f"    {{{PHASE_KINDS.index(ph.kind)}, {ph.transition or 0}, {ep}, {ph.start}, "
            f"{ph.n}, {ph.K.shape[0]}, {f32(ph.u_max)}, {f32(ph.theta_max)}, "
        )
        if ph.kind == "transition":
            p = f"rdip_t{ph.transition:02d}"
            ad = f"RDIP_EST(&{p}_ad)" if ph.adaptive is not None else "0"
            u = f"{p}_uc" if _led(ph, tables) else f"{p}_u"
            rows.append(
                head + f"{p}_x, {u}, {p}_K, RDIP_EST({p}_Ad), RDIP_EST({p}_Bd), "
                f"RDIP_EST({p}_L), {ad}, 0, {{0.0f, 0.0f, 0.0f}}}}"
            )
        else:
            parts.append(
                f"static const float rdip_p{i:02d}_x[1][RDIP_NX] = {{{_block(ph.x_ref[0])}}};"
                f" /* {ph.label} */"
            )
            rows.append(
                head + f"rdip_p{i:02d}_x, rdip_u_zero, &rdip_hold_K[{ep}], "
                f"RDIP_EST(&rdip_hold_Ad[{ep}]), RDIP_EST(&rdip_hold_Bd[{ep}]), "
                f"RDIP_EST(&rdip_hold_L[{ep}]), 0, {_friction_row(ph)}}}"
            )
    parts += [
        "",
        "static const rdip_phase_t rdip_phases[RDIP_N_PHASES] = {\n" + ",\n".join(rows) + "\n};",
        _PHASE_FUNCTIONS,
    ]
    return "\n".join(parts)


def _friction_row(ph) -> str:
    """A hold's rdip_phase_t friction fields: has_friction, {a_alpha, a_beta, gain}."""
    f = ph.friction
    if f is None:
        return "0, {0.0f, 0.0f, 0.0f}"
    return "1, {" + ", ".join(f32(v) for v in f) + "}"


def _led(ph, tables: RunTables) -> bool:
    """Does transition `ph`'s controller u_ref differ (in float) from the run's u* (a design
    with drive_lag: the feedforward leads the drive's lag)?"""
    u_star = tables.transition(ph.transition).u_ref
    return not np.array_equal(np.float32(ph.u_ref[: ph.n]), np.float32(u_star))


def _adaptive_tables(p: str, ph, rows_g: list[int]) -> list[str]:
    """Transition `ph`'s adaptive tables (prefix `p`): G's rows `rows_g` (the others are zero,
    rdip.export.estimator checked), K_c, L_c and their rdip_adaptive_t."""
    ad, n = ph.adaptive, ph.n
    nd, g = ad.n_dir, len(rows_g)
    out = [f"/* transition {ph.transition}: adaptive tracking, {nd} directions */"]
    if g:
        out.append(
            f"static const float {p}_G[{n}][{g}][{nd}] = {{\n{_rows(ad.G[:, rows_g, :])}\n}};"
        )
    out += [
        f"static const float {p}_Kc[{n}][{nd}] = {{\n{_rows(ad.K_c)}\n}};",
        f"static const float {p}_Lc[{n}][{nd}][3] = {{\n{_rows(ad.L_c)}\n}};",
        f"static const rdip_adaptive_t {p}_ad = {{{nd}, {g}, "
        + (f"rdip_g_row, &{p}_G[0][0][0], " if g else "0, 0, ")
        + f"&{p}_Kc[0][0], &{p}_Lc[0][0][0], {_literals(np.array([ad.bound]))[0]}}};",
    ]
    return out


_ADAPTIVE_DOC = """\
 *                         update   c += L_c innov (after dx's update; before the law),
 *                                  then c *= bound / |c| where |c| > bound > 0
 *                         law      u = u_ref - K (x_hat - x_ref) - K_c . c
 *                         predict  dx+ = Ad dx + Bd (u - u_ref) + G c
 *                       c restarts at zero in each transition; holds leave it alone. With RDIP_DELAY_STEPS = 1 the law is the next
 *                       step's (K_c of step j + 1 while in the same transition, none in the
 *                       next phase)."""


_PHASE_FUNCTIONS = r"""
const rdip_phase_t *rdip_phase_table(int i)
{
    return i >= 0 && i < RDIP_N_PHASES ? &rdip_phases[i] : 0;
}

int rdip_phase_at(int32_t k, int32_t *j)
{
    int lo = 0, hi = RDIP_N_PHASES - 1;
    if (k >= RDIP_N_TOUR_STEPS) {
        k = RDIP_N_TOUR_STEPS - 1;
    } else if (k < 0) {
        k = 0;
    }
    while (lo < hi) { /* the last phase starting at or before k */
        int mid = (lo + hi + 1) / 2;
        if (rdip_phases[mid].start <= k) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    *j = k - rdip_phases[lo].start;
    return lo;
}
"""
