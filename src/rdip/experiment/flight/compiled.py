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
The header it builds against (`rdip_tables.h`) is written here from the constants' and the
table types' one description (rdip.export.c_interface; the constants as exact doubles), and the
ctypes classes of rdip_phase_t, rdip_adaptive_t, rdip_ctrl_t and rdip_loop_t are its too.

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
import inspect
import os
import shutil
import tempfile
import types
from pathlib import Path

import casadi as ca
import numpy as np

from rdip.core.cbuild import build_library, compiler
from rdip.core.cdecl import c_defines
from rdip.core.errors import RdipError, choose
from rdip.core.hardware import ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.core.params import Params
from rdip.experiment.flight.loop import ExperimentLog, fault_record
from rdip.export.c_controller import fault_sentence
from rdip.export.c_interface import (
    C_SRC,
    CONTROLLER_SOURCES,
    DOUBLE,
    DT_DEFINE,
    NX_DEFINE,
    PHASE_KINDS,
    controller_defines,
    settings,
    tables_types,
)
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Schedule
from rdip.feedback.supervisor import FaultRecord
from rdip.rig.plant import PlantProfile, encoder_offsets, push_table, rig_params
from rdip.rig.simulated import _step_function

_HERE = Path(__file__).parent
_FLAGS = ("-std=gnu11", "-O2", "-Wall", "-DRDIP_SIM", "-DRDIP_REAL_DOUBLE", "-lm")
_D, _P = ctypes.c_double, ctypes.c_void_p


_Phase, _Adaptive = DOUBLE["rdip_phase_t"], DOUBLE["rdip_adaptive_t"]
_Public, _Loop = DOUBLE["rdip_ctrl_t"], DOUBLE["rdip_loop_t"]  # rdip_ctrl_t: its leading part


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
    (the controller's settings TransitionController's defaults: each run sets its own), and the
    table types (double)."""
    parts = (
        c_defines((NX_DEFINE, DT_DEFINE), "double", {"RDIP_DT": SAMPLE_PERIOD}),
        controller_defines("double", _default_settings(), MAX_DIR),
        tables_types("double"),
        '#include "rdip_sim.h"',
    )
    return (
        "/* rdip_tables.h of the simulator's build: written by rdip.experiment.flight.compiled"
        " from rdip.export.c_interface. */\n#ifndef RDIP_TABLES_H\n#define RDIP_TABLES_H\n\n"
        + "\n\n".join(parts)
        + "\n\n#endif\n"
    )


def _default_settings() -> types.SimpleNamespace:
    """TransitionController's default settings, no latency estimate (the schedule's default)."""
    sig = inspect.signature(TransitionController).parameters.values()
    defaults = {p.name: p.default for p in sig if p.default is not p.empty}
    return types.SimpleNamespace(**defaults, latency_max=0, latency_offset=0)


@functools.cache
def _library(substeps: int, with_lag: bool) -> ctypes.CDLL:
    """Build (cached by content) the loop with this plant variant."""
    fn = _step_function(substeps, with_lag)
    cg = ca.CodeGenerator("plant_step.c", {"with_header": False, "casadi_int": "long long"})
    cg.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cg.generate(tmp + os.sep)
        for name in CONTROLLER_SOURCES:
            shutil.copy(C_SRC / name, d)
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
            PHASE_KINDS.index(ph.kind), ph.transition or 0, ph.equilibrium.index,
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
        **settings(ctl), ddot=hooks and hooks[0], dgemv=hooks and hooks[1],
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


def _fault(f, schedule: Schedule, ctl: TransitionController) -> FaultRecord | None:
    """The controller's FaultRecord from the C record `f` (rdip_fault_t; rdip.export.
    c_controller's reading)."""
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
