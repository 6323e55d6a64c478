"""The C interface of the controller and the compiled loop, declared once: every struct whose
layout Python and C share (field, C type with "real" = float or double per build, array
length, meaning) and every constant of the headers (its value from the Python module that
owns it, or given per build).

Made from it (rdip.core.cdecl):
  c_src/rdip_controller_types.h  the controller's state rdip_ctrl_t, its fault record, modes
                                 and fault reasons (checked in; rdip_controller.h includes it)
  c_loop/rdip_loop.h             the compiled loop's rdip_loop_t (checked in)
  rdip_tables.h's parts          the #define blocks and the table types rdip_phase_t,
                                 rdip_adaptive_t: float in the export (rdip.export.c,
                                 .c_estimator), double in the simulator's build
                                 (rdip.experiment.flight.compiled), written with the tables
  FLOAT, DOUBLE                  the ctypes classes of each build, by C name
`python -m rdip.export.c_headers --write` rewrites the checked-in headers;
tests/test_c_interface.py fails while they are not current.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from rdip.core.cdecl import (
    REAL,
    Field,
    Int,
    Real,
    Struct,
    Text,
    c_defines,
    c_struct,
    ctypes_structs,
    generated_header,
)
from rdip.core.hardware import ENCODER_CPR, ENCODER_RESOLUTION
from rdip.core.model import NX
from rdip.experiment.flight.loop import MODES
from rdip.feedback import friction as FR
from rdip.feedback import latency as LAT
from rdip.feedback import supervisor as S
from rdip.feedback.estimator import NE
from rdip.feedback.supervisor import ENCODER_NAMES

GENERATOR = __name__
C_SRC = Path(__file__).with_name("c_src")
C_LOOP = Path(__file__).parents[1] / "experiment" / "flight" / "c_loop"
TYPES_HEADER = C_SRC / "rdip_controller_types.h"
# The controller's C sources (c_src/), what every build of it compiles: the export copies them
# next to its tables, the simulator's build next to its own.
CONTROLLER_SOURCES = ("rdip_controller.h", TYPES_HEADER.name, "rdip_controller.c")
LOOP_HEADER = C_LOOP / "rdip_loop.h"
LENGTHS = {"RDIP_NX": NX, "RDIP_NE": NE}  # the array lengths the ctypes classes hold
PHASE_KINDS = ("hold", "transition")  # rdip_phase_t.kind: RDIP_HOLD, RDIP_TRANSITION
MODE_DOCS = {
    "hold": "",
    "transition": "",
    "fault": "the step the fault was found",
    "brake": "braking the arm to rest",
    "stopped": "at rest: u = 0, disable the drive",
}
# rdip_fault_t.reason (RDIP_FAULT_*: the index) and what value[] / detail hold.
FAULT_REASONS = {
    "none": "",
    "theta": "|theta| > limit + margin; value[0] = |theta|",
    "theta_stop": "would stop beyond it; value = theta, rate, |stop|",
    "pendulum": "detail 1 alpha, 2 beta; value[0] = |error| [rad]",
    "encoder": "detail = encoder 0..2; value[0] = counts, value[1] = the gate^2 [counts^2]; "
    "samples",
    "frozen": "detail = samples unchanged; value = turned [rad], rate",
    "drive": "value = rate change measured, commanded [rad/s] at the closest latency (detail "
    "[samples]), the gate^2",
    "external": "rdip_ctrl_stop: the caller's (a link, an operator)",
}
FAULT_NAMES = tuple(FAULT_REASONS)  # by rdip_fault_t.reason

# ---- the structs -------------------------------------------------------------------------

FAULT = Struct("rdip_fault_t", "", (
    Field("reason", "int32_t", "RDIP_FAULT_*; RDIP_FAULT_NONE while there is no fault"),
    Field("step", "int32_t", "the step it was found at"),
    Field("phase", "int32_t", "its phase (index for rdip_phase_table)"),
    Field("brake_start", "int32_t", "the first step the brake command is applied over"),
    Field("at_rest", "int32_t", "the step the arm was found at rest; -1 while braking"),
    Field("detail", "int32_t", "see RDIP_FAULT_*"),
    Field("samples", "int32_t", "RDIP_FAULT_ENCODER: samples running over the gate"),
    Field("rate_source", "int32_t", "the brake's arm rate came first from 0 the theta "
          "encoder or 1 dead reckoning ..."),
    Field("rate_switches", "int32_t", "... and switched between the two this often since"),
    Field("u_max", REAL, "the brake's limit (the faulted phase's) [rad/s^2]"),
    Field("theta_limit", REAL, "theta_max + margin [rad]"),
    Field("rate_at_fault", REAL, "[rad/s]"),
    Field("value", REAL, "see RDIP_FAULT_*", (3,)),
))  # fmt: skip

# The controller's settings: rdip_ctrl_t's (rdip_ctrl_init sets them from the RDIP_* of the
# same names), rdip_loop_t's (the simulator's run's) and the export's #defines.
SETTINGS = (
    Field("delay_steps", "int32_t", "the computation delay [samples]: 0 or 1"),
    Field("encoder_checks", "int32_t", "supervisor checks (3)-(5) on (1) or off (0)"),
    Field("theta_margin", REAL, "[rad] beyond theta_max: a fault"),
    Field("neighbourhood", REAL, "[rad] pendulum error: a fault"),
    Field("encoder_gate", REAL, "[counts] innovation gate"),
    Field("brake_tau", REAL, "[s] the brake's time constant"),
    Field("rest_rate", REAL, "[rad/s] at rest below"),
    Field("latency_max", "int32_t", "> 0 (with delay_steps 1): estimate a latency of 0 .. this "
          "many samples beyond the delay and predict over it ..."),
    Field("latency_offset", "int32_t", "... less this many (the drive lag's, which it also "
          "sees)"),
)  # fmt: skip

ARM = Struct("rdip_arm_t", "The supervisor's arm rate (rdip.feedback.supervisor.ArmMonitor).", (
    Field("theta", REAL, "ring of readings, newest at theta_head", ("RDIP_HISTORY",)),
    Field("u", REAL, "ring of the commands returned, newest at u_head", ("RDIP_HISTORY",)),
    Field("s1s", REAL, "ring of the rate window's weighted sums, ...", ("RDIP_DRIVE_RING",)),
    Field("sums", REAL, "... and of the drive window's sums, newest at ring_head",
          ("RDIP_DRIVE_RING",)),
    *(Field(n, "int32_t") for n in ("theta_len", "theta_head", "u_len", "u_head", "ring_head")),
    *(Field(n, "int32_t") for n in ("k", "k_u", "steps", "run", "win", "drive", "reckoned")),
    *(Field(n, REAL) for n in ("rate", "reck_w", "reck_theta")),
    Field("s0", REAL, "the Python ArmMonitor's running sums", only="RDIP_SIM"),
    Field("s1", REAL, only="RDIP_SIM"),
    Field("drive_sum", REAL, only="RDIP_SIM"),
))  # fmt: skip

CTRL = Struct("rdip_ctrl_t", "", (
    "For the caller to read (logging):",
    Field("mode", "int32_t", "RDIP_MODE_*"),
    Field("phase", "int32_t", "the phase of the last tracked step (rdip_phase_table)"),
    Field("drive_enabled", "int32_t", "0 once stopped"),
    Field("x_est", REAL, "the state estimate at the last step (after a fault: theta and "
          "theta_dot are the brake's)", ("RDIP_NX",)),
    Field("x_ref", REAL, "the reference at the last tracked step", ("RDIP_NX",)),
    Field("fault", "rdip_fault_t"),
    "Settings, set from rdip_tables.h by rdip_ctrl_init (change before the first step):",
    *SETTINGS,
    "Internal:",
    Field("dx_pred", REAL, "the predicted error (the filter's state)", ("RDIP_NE",)),
    *(Field(n, REAL) for n in ("dx7", "w", "theta")),
    Field("gate", REAL, shape=(3,)),
    Field("ms", REAL, "the innovations' running mean square [rad^2] ...", (3,)),
    Field("gate2", REAL, "... the encoder gates^2 from it [rad^2] ...", (3,)),
    Field("drive_gate2", REAL, "... and the drive gate^2 [(rad/s)^2]"),
    Field("n_noise", "int32_t", "samples in ms (up to RDIP_NOISE_SAMPLES)", (3,)),
    Field("cur", "int32_t"),
    Field("over", "int32_t", shape=(3,)),
    Field("first_over", "int32_t", shape=(3,)),
    *(Field(n, "int32_t") for n in ("reckoning", "retrust_from", "rest")),
    Field("c_dir", REAL, "the parameter errors' estimate c (adaptive tracking)",
          ("RDIP_MAX_DIR",)),
    Field("latency", "int32_t", "the latency estimate [samples]"),
    Field("sent_head", "int32_t", "the newest in sent, the commands returned (the last one: "
          "applied next)"),
    Field("lat_score", REAL, shape=("RDIP_LATENCY_RING",)),
    Field("sent", REAL, shape=("RDIP_LATENCY_RING",)),
    Field("friction", REAL, "joint 2's Coulomb friction [N m] as the holds estimate it"),
    Field("arm", "rdip_arm_t"),
), mirror="latency_offset")  # fmt: skip

ADAPTIVE = Struct("rdip_adaptive_t", "A transition's adaptive tables "
    "(rdip.feedback.adaptive.AdaptiveTables), rows n = the phase's n (row-major, flat):", (
    Field("n_dir", "int32_t", "parameter directions estimated (<= RDIP_MAX_DIR)"),
    Field("g_rows", "int32_t", "rows of G stored per step ..."),
    Field("g_row", "const int32_t *{}", "... the states they are (the other rows of G are "
          "zero; the simulator's build stores all RDIP_NX rows, NULL)"),
    Field("G", "const real *{}", "(n, g_rows, n_dir) [state units per unit c]"),
    Field("K_c", "const real *{}", "(n, n_dir) [rad/s^2 per unit c]"),
    Field("L_c", "const real *{}", "(n, n_dir, 3) [per rad of innovation]"),
    Field("bound", REAL, "> 0: c is projected onto |c| <= bound after each update (0: never)"),
))  # fmt: skip

PHASE = Struct("rdip_phase_t", "A phase of the tour; local step j reads row min(j, rows - 1):", (
    Field("kind", "int32_t", "RDIP_HOLD or RDIP_TRANSITION"),
    Field("transition", "int32_t", "catalogue number; 0 for a hold"),
    Field("ep", "int32_t", "the held equilibrium (hold) or the target (transition)"),
    Field("start", "int32_t", "tour steps [start, start + n)"),
    Field("n", "int32_t"),
    Field("rows", "int32_t", "table rows: n, or 1 for a hold"),
    Field("u_max", REAL, "[rad/s^2]"),
    Field("theta_max", REAL, "[rad]"),
    Field("x_ref", "const real (*{})[RDIP_NX]"),
    Field("u_ref", "const real *{}"),
    Field("K", "const real (*{})[RDIP_NX]"),
    Field("Ad", "const real (*{})[RDIP_NX][RDIP_NX]"),
    Field("Bd", "const real (*{})[RDIP_NX]"),
    Field("L", "const real (*{})[RDIP_NE][3]"),
    Field("adaptive", "const rdip_adaptive_t *{}", "NULL: no parameter estimate (every hold)"),
    Field("has_friction", "int32_t", "1: a hold that estimates and compensates joint 2's "
          "Coulomb friction with these terms (rdip.feedback.friction):"),
    Field("friction", REAL, "[N m s/rad] x 2 per rate correction, [rad/s^2 per N m]", (3,)),
))  # fmt: skip

LOOP = Struct("rdip_loop_t", "One run of rdip_loop_run / rdip_loop_replay "
    "(rdip.experiment.flight.compiled fills it):", (
    "the schedule",
    Field("phases", "const rdip_phase_t *{}"),
    Field("n_phases", "int32_t"),
    Field("n_steps", "int32_t"),
    "the controller's settings (TransitionController's)",
    *SETTINGS,
    "the plant (PlantProfile, rig_params(...).vector())",
    Field("p", "const double *{}"),
    *(Field(n, "double") for n in ("tau", "accel_limit", "gain")),
    Field("with_lag", "int32_t"),
    Field("quantise", "int32_t"),
    Field("loop_delay", "int32_t", "samples, PlantProfile.loop_delay"),
    Field("ring", "double *{}", "(max(loop_delay, 1)) commands not yet applied, zeros"),
    Field("offset", "const double *{}", "(3) encoder zero offsets [rad] or NULL"),
    Field("noise", "const double *{}", "(n_steps, 3) [rad] or NULL"),
    Field("res", "double", "encoder resolution [rad]", (3,)),
    Field("n_push", "int32_t", "pushes, sorted by sample (stable): sample, state index, dv"),
    Field("push_step", "const int32_t *{}"),
    Field("push_index", "const int32_t *{}"),
    Field("push_dv", "const double *{}"),
    Field("z", "double", "x (7), u_actual: the start, then the end state", (8,)),
    Field("w", "double *{}", "CasADi work vectors"),
    Field("iw", "casadi_int *{}"),
    Field("ddot", "ddot_fn {}", "numpy's OpenBLAS, or NULL (rdip_sim.h)"),
    Field("dgemv", "dgemv_fn {}"),
    "the log, (n_steps, .) each",
    *(Field(n, "double *{}") for n in ("y", "x_true", "x_est", "x_ref", "u", "u_actual")),
    Field("mode", "int8_t *{}"),
))  # fmt: skip

_SHARED = (FAULT, CTRL, ADAPTIVE, PHASE)
FLOAT = ctypes_structs(_SHARED, ctypes.c_float, LENGTHS)
DOUBLE = ctypes_structs((*_SHARED, LOOP), ctypes.c_double, LENGTHS, frozenset({"RDIP_SIM"}))

# ---- the constants -----------------------------------------------------------------------

NX_DEFINE = Int("RDIP_NX", NX, "states (the order: below)")
DT_DEFINE = Real("RDIP_DT", None, "the control period [s]")
# The law's API (rdip_lookup and friends; the export's alone).
LAW_DEFINES = (
    NX_DEFINE,
    Int("RDIP_N_TRANSITIONS", None, "transitions in the flight order"),
    Int("RDIP_N_EQUILIBRIA", None, "equilibria, index = EP number"),
    DT_DEFINE,
    Text("RDIP_PARAMS_HASH", None, "the run folder's parameters"),
    "",
    Int("RDIP_OK", 0),
    Text("RDIP_E_TRANSITION", "(-1)", "no such transition number (or equilibrium index)"),
    Text("RDIP_E_STEP", "(-2)", "k outside [0, n_steps)"),
)
# The exported tour's own (the simulator's build takes its tables at run time).
TOUR_DEFINES = (
    Text("RDIP_DT_EXACT", None, "the run's dt [s] as a double (RDIP_DT: its float)"),
    Int("RDIP_N_PHASES", None, "hold, transition, hold, ..."),
    Int("RDIP_N_TOUR_STEPS", None, "the tour: steps 0 .. RDIP_N_TOUR_STEPS-1"),
    Int("RDIP_ADAPTIVE", None, "adaptive tracking: transitions estimate c"),
    Int("RDIP_QUANTISED", None, "the Kalman gains assume quantised encoders ..."),
    Real("RDIP_NOISE_STD", None, "... and this encoder noise [rad]"),
)
# What rdip_controller.c reads, in both builds.
CONTROLLER_DEFINES = (
    Int("RDIP_NE", NE, "estimated states: angles and rates"),
    *(Int(f"RDIP_{k.upper()}", i, "rdip_phase_t.kind" if i == 0 else "") for i, k in enumerate(PHASE_KINDS)),
    Int("RDIP_MAX_DIR", None, "the most directions a transition estimates (rdip_ctrl_t.c_dir)"),
    "The controller's settings, rdip_ctrl_init sets rdip_ctrl_t's from them: TransitionController's "
    "as `rdip run` flew it (the simulator's build sets each run's own).",
    *((Real if f.type == REAL else Int)(f"RDIP_{f.name.upper()}", None, f.doc) for f in SETTINGS),
    *(Int(f"RDIP_CPR_{n.upper()}", c, "counts per revolution") for n, c in zip(ENCODER_NAMES, ENCODER_CPR, strict=True)),
    *(Real(f"RDIP_ENC_RES_{n.upper()}", float(r), "2 pi / CPR [rad]") for n, r in zip(ENCODER_NAMES, ENCODER_RESOLUTION, strict=True)),
    "The latency estimate's and the holds' friction estimate's constants (rdip.feedback.latency, "
    ".friction).",
    Real("RDIP_LATENCY_FORGET", LAT.LATENCY_FORGET, "its scores' forgetting per sample"),
    Real("RDIP_LATENCY_SWITCH", LAT.LATENCY_SWITCH, "it moves below this x the current ..."),
    Real("RDIP_LATENCY_EVIDENCE", LAT.LATENCY_EVIDENCE, "... and by more [(rad/s)^2]"),
    Real("RDIP_FRICTION_GATE", FR.FRICTION_GATE, "holds: joint 2 friction counted above [rad/s]"),
    Real("RDIP_FRICTION_FORGET", FR.FRICTION_FORGET, "... its estimate's forgetting per sample"),
    Real("RDIP_FRICTION_WIDTH", FR.FRICTION_WIDTH, "... compensated in full above [rad/s]"),
    "The supervisor's constants (rdip.feedback.supervisor; docs/reference/reliability.md).",
    Int("RDIP_GATE_SAMPLES", S.GATE_SAMPLES, "samples running over the gate: a fault"),
    Int("RDIP_GATE_WARMUP", S.GATE_WARMUP, "samples before checks (3)-(5) start"),
    Int("RDIP_REST_SAMPLES", S.REST_SAMPLES, "samples at rest before the drive is disabled"),
    Int("RDIP_RATE_WINDOW", S.RATE_WINDOW, "samples of the arm-rate estimate"),
    Real("RDIP_STOP_LATENCY", S.STOP_LATENCY, "[s] before the brake acts (look-ahead)"),
    Int("RDIP_HISTORY", S.HISTORY, "samples of readings and commands kept"),
    Int("RDIP_FROZEN_SAMPLES", S.FROZEN_SAMPLES, "frozen encoder: samples unchanged, ..."),
    Real("RDIP_FROZEN_RATE", S.FROZEN_RATE, "... reckoned rate beyond [rad/s] ..."),
    Real("RDIP_FROZEN_ANGLE", S.FROZEN_ANGLE, "... or turned beyond [rad] ..."),
    Real("RDIP_FROZEN_DRIFT", S.FROZEN_DRIFT, "... + this [rad/s] x the time"),
    Int("RDIP_DRIVE_WINDOW", S.DRIVE_WINDOW, "drive check: samples, ..."),
    Real("RDIP_DRIVE_GATE", S.DRIVE_GATE, "... rate change off by more [rad/s] ..."),
    Int("RDIP_DRIVE_LATENCY", S.DRIVE_LATENCY, "... at every drive latency 0 .. this [samples]"),
    Int("RDIP_NOISE_SAMPLES", S.NOISE_SAMPLES, "noisy gates: RMS time constant [samples], ..."),
    Real("RDIP_NOISE_MAX", S.NOISE_MAX, "... its cap [counts], ..."),
    Real("RDIP_ENCODER_SIGMAS", S.ENCODER_SIGMAS, "... the encoder gate's multiple, ..."),
    Real("RDIP_DRIVE_SIGMAS", S.DRIVE_SIGMAS, "... the drive gate's of the rate noise ..."),
    Real("RDIP_RATE_NOISE_GAIN", S.RATE_NOISE_GAIN, "... per rad of theta noise [1/s]"),
    Real("RDIP_RETRUST_RATE", S.RETRUST_RATE, "[rad/s] the encoder trusted again within"),
)  # fmt: skip

# The rings of rdip_ctrl_t (C expressions of the constants above).
RINGS = (
    "The drive check reads the rate window's weighted sum and the drive window's sum of the "
    "last RDIP_DRIVE_RING steps (its latency hypotheses look up to RDIP_DRIVE_LATENCY steps "
    "back).",
    Text("RDIP_DRIVE_RING", "(RDIP_DRIVE_WINDOW + RDIP_DRIVE_LATENCY + 1)"),
    "The latency estimate's scores and the commands in flight: latencies 0 .. RDIP_DRIVE_LATENCY.",
    Text("RDIP_LATENCY_RING", "(RDIP_DRIVE_LATENCY + 1)"),
)


def settings(ctl) -> dict[str, int | float]:
    """The controller's settings by field name (SETTINGS) from `ctl` (a TransitionController, or
    anything with its delay_steps, theta_margin, neighbourhood, encoder_gate (None: no
    checks), brake_tau, rest_rate, latency_max, latency_offset)."""
    gate = ctl.encoder_gate
    return {
        "delay_steps": int(ctl.delay_steps),
        "encoder_checks": int(gate is not None),
        "theta_margin": float(ctl.theta_margin),
        "neighbourhood": float(ctl.neighbourhood),
        "encoder_gate": float(gate if gate is not None else 0.0),
        "brake_tau": float(ctl.brake_tau),
        "rest_rate": float(ctl.rest_rate),
        "latency_max": int(ctl.latency_max),
        "latency_offset": int(ctl.latency_offset),
    }


def controller_defines(real: str, ctl, max_dir: int) -> str:
    """CONTROLLER_DEFINES in the build of `real` (float, double) with `ctl`'s settings."""
    values = {f"RDIP_{k.upper()}": v for k, v in settings(ctl).items()}
    return c_defines(CONTROLLER_DEFINES, real, {**values, "RDIP_MAX_DIR": max_dir})


def tables_types(real: str) -> str:
    """What rdip_controller.c reads of its tables: their types and lookups (float in the
    export's rdip_tables.h, double in the simulator's)."""
    return f"""#include <stdint.h>

{c_struct(ADAPTIVE, real)}

{c_struct(PHASE, real)}

/* Phase i (0 .. RDIP_N_PHASES-1 in an export) of the tour, or NULL. */
const rdip_phase_t *rdip_phase_table(int i);

/* The phase (index) of tour step k, clamped to [0, RDIP_N_TOUR_STEPS) in an export, and its
 * local step *j. */
int rdip_phase_at(int32_t k, int32_t *j);"""


def _codes(prefix: str, docs: dict[str, str]) -> str:
    return c_defines(
        [Int(f"{prefix}{k.upper()}", i, d) for i, (k, d) in enumerate(docs.items())], "float"
    )


def types_header() -> str:
    """c_src/rdip_controller_types.h."""
    if tuple(MODE_DOCS) != MODES:
        raise AssertionError(f"MODE_DOCS {tuple(MODE_DOCS)} are not the loop's MODES {MODES}")
    body = f"""/* Modes (the indices of rdip.experiment.flight.loop.MODES). */
{_codes("RDIP_MODE_", MODE_DOCS)}

/* Why the supervisor stopped (rdip_fault_t.reason); value[] / detail hold the figures. */
{_codes("RDIP_FAULT_", FAULT_REASONS)}

{c_struct(FAULT, "rdip_real")}

{c_defines(RINGS[:2], "float")}

{c_struct(ARM, "rdip_real")}

{c_defines(RINGS[2:], "float")}

{c_struct(CTRL, "rdip_real")}"""
    doc = (
        "The controller's state and its codes (rdip_controller.h says what they mean), as "
        f"{GENERATOR} declares them for C and for the ctypes bindings. rdip_controller.h "
        "includes it after rdip_tables.h (the RDIP_* constants) and rdip_real."
    )
    return generated_header(TYPES_HEADER.name, GENERATOR, doc, body)


def loop_header() -> str:
    """c_loop/rdip_loop.h."""
    doc = (
        "The compiled loop's run (rdip_loop.c), as rdip.experiment.flight.compiled fills it "
        "through the ctypes class of the same description."
    )
    body = f'#include "rdip_controller.h"\n\n{c_struct(LOOP, "double")}'
    return generated_header(LOOP_HEADER.name, GENERATOR, doc, body)


def generated() -> dict[Path, str]:
    """The checked-in headers made from this description: path -> text."""
    return {TYPES_HEADER: types_header(), LOOP_HEADER: loop_header()}
