"""The closed loop in compiled code: `run_experiment_compiled` flies the whole tour of
`rdip.experiment.flight.loop.run_experiment` (built-in simulated rig, Python controller) in one native
call and returns the same `ExperimentLog`, equal to it to the last bit on the machines where
it was measured (tests/test_fastloop.py).

The library (built once per plant variant, cached by rdip.core.cbuild) holds:
  plant       CasADi's generated C of `rdip.rig.simulated._step_function` (the one model
              definition; the same code the Python path calls through rdip.core.compiled)
  controller  rdip/export/c_src/rdip_controller.c built with RDIP_SIM (double, the Python
              controller's order of operations) on the Schedule's own float64 tables, the
              adaptive transitions' G, K_c, L_c (rdip.feedback.adaptive) included
  loop        c_loop/rdip_loop.c: encoders, controller, the loop's delay and drive cut-off,
              plant, logging
The header it builds against (`rdip_tables.h`) is written here from the Python supervisor's
constants, as exact doubles.

Bit-identity needs the C to do the Python's floating-point operations in its order. The only
ones not spelled out in the Python are numpy's `L @ innov`, `Ad @ full`, and with adaptive
tracking `L_c[j] @ innov`, `G[j] @ c` (cblas_dgemv) and `K @ full`, `K_c[j] @ c` (cblas_ddot)
of OpenBLAS, whose kernels (FMA, lane sums) depend on the CPU: the C calls numpy's own
OpenBLAS through the same cblas entry points (`blas=True`, default), or, with `blas=False` or
without that library, the order measured for OpenBLAS 0.3's Haswell/SkylakeX kernels
(rdip_loop.c: dgemv of any size; ddot below 16 terms, so up to 15 parameter directions);
`rdip.experiment.flight.kernel_order` checks whether the running numpy agrees with that order (the
OpenBLAS 0.3.31 Haswell kernel sums short dots without FMA: it does not). The encoders' zero offsets and noise (noise_std > 0) are drawn in
Python beforehand, from the same Generator in the same order as the plant and `read_encoders`
(offsets at construction, then noise per sample). The profile's other imperfections (Coulomb
friction in the parameter vector, actuator gain, the loop's delay ring buffer, pushes) are done
in the C as `SimulatedRig` and `run_experiment` do them.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import shutil
import tempfile
import types
from pathlib import Path

import casadi as ca
import numpy as np

from rdip.core.cbuild import build_library, compiler
from rdip.core.errors import RdipError, choose
from rdip.core.hardware import ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.core.params import Params
from rdip.experiment.flight.loop import ExperimentLog, fault_record
from rdip.export.c_controller import fault_sentence
from rdip.feedback import friction as FR
from rdip.feedback import latency as LAT
from rdip.feedback import supervisor as S
from rdip.feedback.controller import TransitionController
from rdip.feedback.estimator import NE
from rdip.feedback.schedule import Schedule
from rdip.feedback.supervisor import FaultRecord
from rdip.rig.plant import PlantProfile, encoder_offsets, push_table, rig_params
from rdip.rig.simulated import _step_function

_HERE = Path(__file__).parent
_C_SRC = _HERE.parents[1] / "export" / "c_src"
_FLAGS = ("-std=gnu11", "-O2", "-Wall", "-DRDIP_SIM", "-DRDIP_REAL_DOUBLE", "-lm")
_D, _I, _P = ctypes.c_double, ctypes.c_int32, ctypes.c_void_p


class _Phase(ctypes.Structure):  # rdip_sim.h's rdip_phase_t
    _fields_ = [
        *((n, _I) for n in ("kind", "transition", "ep", "start", "n", "rows")),
        ("u_max", _D),
        ("theta_max", _D),
        *((n, _P) for n in ("x_ref", "u_ref", "K", "Ad", "Bd", "L", "adaptive")),
        ("has_friction", _I),
        ("friction", _D * 3),
    ]


class _Adaptive(ctypes.Structure):  # rdip_sim.h's rdip_adaptive_t
    _fields_ = [
        *((n, _I) for n in ("n_dir", "g_rows")),
        *((n, _P) for n in ("g_row", "G", "K_c", "L_c")),
        ("bound", _D),
    ]


class _Fault(ctypes.Structure):  # rdip_fault_t with rdip_real = double
    _fields_ = [
        *((n, _I) for n in ("reason", "step", "phase", "brake_start", "at_rest", "detail")),
        *((n, _I) for n in ("samples", "rate_source", "rate_switches")),
        *((n, _D) for n in ("u_max", "theta_limit", "rate_at_fault")),
        ("value", _D * 3),
    ]


class _Public(ctypes.Structure):  # the leading fields of rdip_ctrl_t
    _fields_ = [
        *((n, _I) for n in ("mode", "phase", "drive_enabled")),
        ("x_est", _D * NX),
        ("x_ref", _D * NX),
        ("fault", _Fault),
    ]


class _Loop(ctypes.Structure):  # rdip_loop.c's rdip_loop_t
    _fields_ = [
        ("phases", _P),
        *((n, _I) for n in ("n_phases", "n_steps", "delay_steps", "encoder_checks")),
        *((n, _D) for n in ("theta_margin", "neighbourhood", "encoder_gate", "brake_tau")),
        *((n, _D) for n in ("rest_rate",)),
        ("latency_max", _I),
        ("latency_offset", _I),
        ("p", _P),
        *((n, _D) for n in ("tau", "accel_limit", "gain")),
        *((n, _I) for n in ("with_lag", "quantise", "loop_delay")),
        *((n, _P) for n in ("ring", "offset", "noise")),
        ("res", _D * 3),
        ("n_push", _I),
        *((n, _P) for n in ("push_step", "push_index", "push_dv")),
        ("z", _D * 8),
        ("w", _P),
        ("iw", _P),
        ("ddot", _P),
        ("dgemv", _P),
        *((n, _P) for n in ("y", "x_true", "x_est", "x_ref", "u", "u_actual", "mode")),
    ]


LOOPS = ("auto", "compiled", "python")
MAX_DIR = 32  # parameter directions the compiled controller's estimate holds (the rig has 21)


def choose_loop(loop: str, plant_kind: str, schedule=None) -> str:
    """'compiled' or 'python' for `loop` in LOOPS: 'auto' is compiled for the built-in plant
    when a C compiler is there (and RDIP_NO_COMPILE is unset) and `schedule` (any design,
    adaptive tracking included) fits the compiled controller (`max_directions`), else python."""
    choose(dict.fromkeys(LOOPS), loop, "loop")
    if plant_kind != "builtin":
        why = "the built-in plant"
    elif compiler() is None or os.environ.get("RDIP_NO_COMPILE"):
        why = "a C compiler"
    else:
        why = None
    if why is None and schedule is not None and loop != "python":
        try:
            max_directions(schedule)
        except RdipError as e:
            why = f"a schedule it holds ({e})"
    if loop == "compiled" and why is not None:
        raise RdipError(f"--loop compiled needs {why}; use --loop python")
    if loop == "auto":
        return "compiled" if why is None else "python"
    return loop


def max_directions(schedule, limit: int = MAX_DIR) -> int:
    """The largest n_dir of `schedule`'s adaptive transitions (0: none), checked: 1 to `limit`
    directions. Raises RdipError in one line."""
    nd_max = 0
    for ph in schedule.phases:
        ad = ph.adaptive
        if ad is None:
            continue
        nd = int(ad.n_dir)
        if not 0 < nd <= limit:
            raise RdipError(
                f"{ph.label}: {nd} parameter directions; the compiled controller holds 1 to {limit}"
            )
        nd_max = max(nd_max, nd)
    return nd_max


def tables_header() -> str:
    """The simulator's rdip_tables.h: the constants rdip_controller.c reads, as exact doubles
    (the controller's settings are set again at run time)."""
    names = ("theta", "alpha", "beta")
    rows = {
        "RDIP_NX": NX, "RDIP_NE": NE, "RDIP_HOLD": 0, "RDIP_TRANSITION": 1,
        "RDIP_DT": repr(SAMPLE_PERIOD), "RDIP_DELAY_STEPS": 1, "RDIP_ENCODER_CHECKS": 1,
        **{f"RDIP_ENC_RES_{n.upper()}": repr(float(q)) for n, q in zip(names, ENCODER_RESOLUTION, strict=True)},
        "RDIP_THETA_MARGIN": "0.5", "RDIP_NEIGHBOURHOOD": "1.0",
        "RDIP_ENCODER_GATE": repr(float(S.ENCODER_GATE)), "RDIP_BRAKE_TAU": repr(S.BRAKE_TAU),
        "RDIP_REST_RATE": repr(S.REST_RATE), "RDIP_MAX_DIR": MAX_DIR, "RDIP_LATENCY_MAX": 0, "RDIP_LATENCY_OFFSET": 0,
        "RDIP_LATENCY_FORGET": repr(LAT.LATENCY_FORGET), "RDIP_LATENCY_SWITCH": repr(LAT.LATENCY_SWITCH), "RDIP_LATENCY_EVIDENCE": repr(LAT.LATENCY_EVIDENCE),
        "RDIP_FRICTION_GATE": repr(FR.FRICTION_GATE), "RDIP_FRICTION_FORGET": repr(FR.FRICTION_FORGET), "RDIP_FRICTION_WIDTH": repr(FR.FRICTION_WIDTH),
        **{f"RDIP_{n}": getattr(S, n) for n in ("GATE_SAMPLES", "GATE_WARMUP", "REST_SAMPLES", "RATE_WINDOW", "HISTORY", "FROZEN_SAMPLES", "DRIVE_WINDOW", "DRIVE_LATENCY", "NOISE_SAMPLES")},
        **{f"RDIP_{n}": repr(float(getattr(S, n))) for n in ("STOP_LATENCY", "FROZEN_RATE", "FROZEN_ANGLE", "FROZEN_DRIFT", "DRIVE_GATE", "RETRUST_RATE", "NOISE_MAX", "ENCODER_SIGMAS", "DRIVE_SIGMAS", "RATE_NOISE_GAIN")},
    }  # fmt: skip
    lines = [f"#define {k} {v}" for k, v in rows.items()]
    return (
        "/* rdip_tables.h of the simulator's build: written by rdip.experiment.flight.compiled. */\n"
        "#ifndef RDIP_TABLES_H\n#define RDIP_TABLES_H\n"
        + "\n".join(lines)
        + '\n#include "rdip_sim.h"\n#endif\n'
    )


@functools.cache
def _library(substeps: int, with_lag: bool) -> ctypes.CDLL:
    """Build (cached by content) the loop with this plant variant."""
    fn = _step_function(substeps, with_lag)
    cg = ca.CodeGenerator("plant_step.c", {"with_header": False, "casadi_int": "long long"})
    cg.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cg.generate(tmp + os.sep)
        for src in (_C_SRC / "rdip_controller.c", _C_SRC / "rdip_controller.h"):
            shutil.copy(src, d)
        for src in _HERE.joinpath("c_loop").glob("*.[ch]"):
            shutil.copy(src, d)
        (d / "rdip_tables.h").write_text(tables_header())
        srcs = [d / "rdip_controller.c", d / "rdip_loop.c", d / "plant_step.c"]
        lib = build_library(srcs, "rdip_fastloop", _FLAGS)
    lib.rdip_loop_run.argtypes = [ctypes.POINTER(_Loop), _P]
    lib.rdip_loop_run.restype = ctypes.c_int
    lib.rdip_loop_ctrl_size.restype = ctypes.c_size_t
    lib.rdip_loop_replay.argtypes = [ctypes.POINTER(_Loop), _P, _P, _P, _P]
    lib.rdip_loop_replay.restype = None
    return lib


def build_loop(profile: PlantProfile) -> None:
    """Build (or load from the native-code cache) the loop for this profile's plant, so that a
    flight timed after it leaves the compiler out."""
    _library(profile.substeps, profile.lag > 0)


@functools.cache
def numpy_blas() -> tuple[int, int] | None:
    """(cblas_ddot, cblas_dgemv) addresses of the OpenBLAS numpy calls (its wheels' bundled
    scipy-openblas, ILP64), or None when it is not found."""
    root = Path(np.__file__).parent
    for path in glob.glob(str(root.parent / "numpy.libs" / "*openblas*")):
        lib = ctypes.CDLL(path)
        for pre, suf in (("scipy_", "64_"), ("", "64_")):
            try:
                dot = getattr(lib, f"{pre}cblas_ddot{suf}")
                gemv = getattr(lib, f"{pre}cblas_dgemv{suf}")
            except AttributeError:
                continue
            return ctypes.cast(dot, _P).value, ctypes.cast(gemv, _P).value
    return None


def _phase_tables(schedule: Schedule):
    """(ctypes array of rdip_phase_t, what it points into: keep them alive)."""
    max_directions(schedule)
    keep = []

    def ptr(a):
        a = np.ascontiguousarray(a, dtype=float)
        keep.append(a)
        return a.ctypes.data

    arr = (_Phase * len(schedule.phases))()
    for i, ph in enumerate(schedule.phases):
        arr[i] = _Phase(
            1 if ph.kind == "transition" else 0, ph.transition or 0, ph.equilibrium.index,
            ph.start, ph.n, ph.K.shape[0], ph.u_max, ph.theta_max,
            *(ptr(a) for a in (ph.x_ref, ph.u_ref, ph.K, ph.Ad, ph.Bd, ph.L)),
            _adaptive(ph, keep), int(ph.friction is not None),
            (_D * 3)(*(ph.friction or (0.0, 0.0, 0.0))),
        )  # fmt: skip
    return arr, keep


def _adaptive(ph, keep: list) -> int | None:
    """The address of phase `ph`'s rdip_adaptive_t (None: not adaptive), its arrays in `keep`.
    The C multiplies the Python's own arrays: numpy's products on a C-contiguous row (G[j],
    K_c[j], L_c[j]) are the cblas calls the C makes; another layout would change their order."""
    ad = ph.adaptive
    if ad is None:
        return None
    n, nd = ph.K.shape[0], int(ad.n_dir)
    for name, shape in (("G", (n, NX, nd)), ("K_c", (n, nd)), ("L_c", (n, nd, 3))):
        a = getattr(ad, name)
        if a.shape != shape or a.dtype != np.float64 or not a.flags.c_contiguous:
            raise RdipError(
                f"{ph.label}: adaptive table {name} is {a.dtype} {a.shape}, "
                f"{'' if a.flags.c_contiguous else 'not '}C-contiguous; the compiled loop "
                f"needs float64 {shape}, C-contiguous"
            )
        keep.append(a)
    st = _Adaptive(nd, NX, None, ad.G.ctypes.data, ad.K_c.ctypes.data, ad.L_c.ctypes.data, float(ad.bound))  # fmt: skip
    keep.append(st)
    return ctypes.addressof(st)


def _loop(schedule: Schedule, ctl: TransitionController, blas: bool):
    """(rdip_loop_t with the tables, the settings and the BLAS hooks; what it points into)."""
    phases, keep = _phase_tables(schedule)
    hooks = numpy_blas() if blas else None
    loop = _Loop(
        phases=ctypes.addressof(phases), n_phases=len(schedule.phases), n_steps=schedule.n_steps,
        delay_steps=ctl.delay_steps, encoder_checks=int(ctl.encoder_gate is not None),
        theta_margin=ctl.theta_margin, neighbourhood=ctl.neighbourhood,
        encoder_gate=float(ctl.encoder_gate or 0.0), brake_tau=ctl.brake_tau,
        rest_rate=ctl.rest_rate, latency_max=ctl.latency_max,
        latency_offset=ctl.latency_offset,
        ddot=hooks and hooks[0], dgemv=hooks and hooks[1],
    )  # fmt: skip
    return loop, [phases, keep]


def run_experiment_compiled(
    schedule: Schedule,
    plant_params: Params,
    profile: PlantProfile,
    x0: np.ndarray,
    rng: np.random.Generator | int,
    controller: TransitionController | None = None,
    blas: bool = True,
) -> ExperimentLog:
    """`run_experiment(schedule, SimulatedRig(plant_params, profile, x0, rng), controller,
    profile)` in one native call; x0 (7,) the true start state. `rng` (a Generator, or a seed)
    draws the encoder noise (noise_std > 0; nothing is drawn without). `controller` only gives
    the settings (delay, margins, gates; default `TransitionController(schedule,
    delay_steps=profile.delay_steps)`) and is not stepped. `blas`: the matrix products
    through numpy's OpenBLAS (module doc)."""
    ctl = controller or TransitionController(schedule, delay_steps=profile.delay_steps)
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    n = schedule.n_steps
    lib = _library(profile.substeps, profile.lag > 0)
    fn = _step_function(profile.substeps, profile.lag > 0)
    loop, keep = _loop(schedule, ctl, blas)
    offsets = encoder_offsets(profile, rng)  # drawn first: the plant draws them when built
    noise = rng.normal(0.0, profile.noise_std, (n, 3)) if profile.noise_std > 0 else None
    p = np.ascontiguousarray(rig_params(plant_params, profile).vector(), dtype=float)
    w, iw = np.zeros(max(fn.sz_w(), 1)), np.zeros(max(fn.sz_iw(), 1), dtype=np.int64)
    y, xt, xe, xr = np.empty((n, 3)), np.empty((n, NX)), np.empty((n, NX)), np.empty((n, NX))
    u, ua, mode = np.empty(n), np.empty(n), np.empty(n, dtype=np.int8)
    loop.p, loop.tau, loop.accel_limit = p.ctypes.data, max(profile.lag, 1e-9), profile.accel_limit
    loop.gain = profile.actuator_gain
    loop.with_lag, loop.quantise = int(profile.lag > 0), int(profile.quantise)
    loop.loop_delay = profile.loop_delay
    ring = np.zeros(max(profile.loop_delay, 1))
    loop.ring = ring.ctypes.data
    loop.offset = None if offsets is None else offsets.ctypes.data
    loop.noise = None if noise is None else noise.ctypes.data
    steps, index, dv = _push_arrays(profile)
    loop.n_push = steps.size
    loop.push_step, loop.push_index, loop.push_dv = (a.ctypes.data for a in (steps, index, dv))
    loop.res = (_D * 3)(*ENCODER_RESOLUTION)
    loop.z = (_D * 8)(*np.asarray(x0, dtype=float), 0.0)
    loop.w, loop.iw = w.ctypes.data, iw.ctypes.data
    for name, a in zip(("y", "x_true", "x_est", "x_ref", "u", "u_actual", "mode"), (y, xt, xe, xr, u, ua, mode), strict=True):  # fmt: skip
        setattr(loop, name, a.ctypes.data)
    buf = ctypes.create_string_buffer(lib.rdip_loop_ctrl_size())
    if lib.rdip_loop_run(ctypes.byref(loop), buf) != 0:
        raise RuntimeError("the compiled plant step failed")
    del keep, ring, steps, index, dv
    rec = _fault(_Public.from_buffer(buf).fault, schedule, ctl)
    trn = np.array([ph.transition or 0 for ph in schedule.phases], dtype=np.int16)
    t = np.arange(n) * schedule.dt
    fault = fault_record(types.SimpleNamespace(fault=rec, schedule=schedule), xt)
    reason = None if rec is None else rec.reason
    return ExperimentLog(t, y, xt, xe, xr, u, ua, mode, trn[schedule._index], reason, fault)


def _push_arrays(profile: PlantProfile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pushes as rdip_loop.c reads them: (sample (int32), state index (int32), dv [rad/s]),
    sorted by sample, each sample's in the profile's order (as the plant applies them)."""
    table = sorted(push_table(profile).items())
    steps = np.array([k for k, ps in table for _ in ps], dtype=np.int32)
    index = np.array([i for _, ps in table for i, _ in ps], dtype=np.int32)
    return steps, index, np.array([d for _, ps in table for _, d in ps], dtype=float)


def replay_compiled(
    schedule: Schedule, y: np.ndarray, controller: TransitionController | None = None,
    blas: bool = True,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The compiled controller alone on readings y (n_steps, 3) [rad]: (u (n_steps,)
    [rad/s^2], the time of each rdip_ctrl_step call (n_steps,) [ns])."""
    ctl = controller or TransitionController(schedule)
    lib = _library(4, True)
    loop, keep = _loop(schedule, ctl, blas)
    y = np.ascontiguousarray(y, dtype=float)
    u, ns = np.empty(schedule.n_steps), np.empty(schedule.n_steps, dtype=np.int64)
    buf = ctypes.create_string_buffer(lib.rdip_loop_ctrl_size())
    lib.rdip_loop_replay(ctypes.byref(loop), buf, y.ctypes.data, u.ctypes.data, ns.ctypes.data)
    del keep
    return u, ns


def _fault(f: _Fault, schedule: Schedule, ctl: TransitionController) -> FaultRecord | None:
    """The controller's FaultRecord from the C record (rdip.export.c_controller's reading)."""
    if f.reason == 0:
        return None
    ph = schedule.phases[f.phase]
    sources = ["dead reckoning" if f.rate_source else "theta encoder"]
    for _ in range(f.rate_switches):  # the two alternate
        reckoned = sources[-1] == "dead reckoning"
        sources.append("theta encoder again" if reckoned else "dead reckoning")
    why = fault_sentence(
        f, ph.label, ph.theta_max, ph.u_max, ctl.theta_margin, ctl.neighbourhood
    )  # fmt: skip
    return FaultRecord(
        step=f.step, reason=why, phase=ph.label, u_max=f.u_max, theta_limit=f.theta_limit,
        brake_start=f.brake_start, arm_rate=", then ".join(sources),
        arm_rate_at_fault=f.rate_at_fault, at_rest=None if f.at_rest < 0 else f.at_rest,
    )  # fmt: skip
