"""The exported C controller from Python: `CController(folder)` builds the folder of
`rdip export --format c` (rdip_tables.c + rdip_controller.c, strict C99, rdip.core.cbuild) and
wraps `rdip_ctrl_step` with the interface rdip.experiment.flight.loop.run_experiment flies
(`step(k, y) -> u`, `mode`, `x_est`, `x_ref`, `drive_enabled`, `fault_reason`, `fault`), so
`run_experiment(schedule, plant, CController(folder), profile)` flies the tour with the C code.
The fault reasons are the Python supervisor's sentences, formatted from the C fault record.
"""

from __future__ import annotations

import ctypes
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip.core.cbuild import build_library
from rdip.core.hardware import ENCODER_CPR
from rdip.experiment.flight.loop import MODES
from rdip.export.c_interface import FAULT_NAMES, FLOAT, PHASE_KINDS
from rdip.feedback.supervisor import ENCODER_NAMES, FaultRecord, drive_sentence

_F = ctypes.c_float
_I = ctypes.c_int32
# rdip_ctrl_t's leading part (to latency_offset) and rdip_phase_t, float build
_Public, _Phase = FLOAT["rdip_ctrl_t"], FLOAT["rdip_phase_t"]


@dataclass(frozen=True)
class ExportedTiming:
    """What the loop's fault record reads of `controller.schedule`: dt [s]."""

    dt: float


def load(folder: Path) -> ctypes.CDLL:
    """Build (cached by content) and load the folder's tables and controller."""
    folder = Path(folder)
    lib = build_library([folder / "rdip_tables.c", folder / "rdip_controller.c"], "rdip_ctrl")
    lib.rdip_ctrl_size.restype = ctypes.c_size_t
    lib.rdip_ctrl_init.argtypes = [ctypes.c_void_p]
    lib.rdip_ctrl_init.restype = None
    lib.rdip_ctrl_step.argtypes = [ctypes.c_void_p, _I, ctypes.POINTER(_F), ctypes.c_void_p]
    lib.rdip_ctrl_step.restype = _F
    lib.rdip_ctrl_step_counts.argtypes = [ctypes.c_void_p, _I, ctypes.POINTER(_I), ctypes.c_void_p]
    lib.rdip_ctrl_step_counts.restype = _F
    lib.rdip_ctrl_stop.argtypes = [ctypes.c_void_p, _I]
    lib.rdip_ctrl_stop.restype = None
    lib.rdip_phase_table.argtypes = [ctypes.c_int]
    lib.rdip_phase_table.restype = ctypes.POINTER(_Phase)
    return lib


def header_define(folder: Path, name: str) -> str:
    """The value text of `#define name value` in the folder's rdip_tables.h."""
    text = (Path(folder) / "rdip_tables.h").read_text()
    m = re.search(rf"^#define {name} (\S+)", text, re.MULTILINE)
    if m is None:
        raise KeyError(f"{folder}/rdip_tables.h defines no {name}")
    return m.group(1)


class CController:
    """The C controller of an exported folder; `counts=True` feeds it encoder counts
    (rdip_ctrl_step_counts: y / resolution, rounded) instead of angles."""

    def __init__(self, folder: Path, counts: bool = False):
        self.folder = Path(folder)
        self._lib = lib = load(self.folder)
        self._buf = ctypes.create_string_buffer(lib.rdip_ctrl_size())
        if ctypes.sizeof(_Public) > len(self._buf):
            raise RuntimeError("rdip_ctrl_t is smaller than its public fields: a stale binding")
        self._pub = _Public.from_buffer(self._buf)
        self._counts = counts
        self._y = (_F * 3)()
        self._c = (_I * 3)()
        self._res = 2 * np.pi / np.array(ENCODER_CPR, dtype=float)
        self.schedule = ExportedTiming(float(header_define(self.folder, "RDIP_DT_EXACT")))
        n = int(header_define(self.folder, "RDIP_N_PHASES"))
        self._phases = [lib.rdip_phase_table(i).contents for i in range(n)]
        self._x_est = np.ctypeslib.as_array(self._pub.x_est)
        self._x_ref = np.ctypeslib.as_array(self._pub.x_ref)
        self._stop_reason: str | None = None
        self.reset()

    def reset(self) -> None:
        self._lib.rdip_ctrl_init(self._buf)
        self._stop_reason = None

    def step(self, k: int, y) -> float:
        """Measured angles y = (theta, alpha, beta) [rad] at step k -> u [rad/s^2]."""
        if self._counts:
            c = self._c
            c[0], c[1], c[2] = (int(v) for v in np.rint(np.asarray(y) / self._res))
            return float(self._lib.rdip_ctrl_step_counts(self._buf, k, c, None))
        b = self._y
        b[0], b[1], b[2] = float(y[0]), float(y[1]), float(y[2])
        return float(self._lib.rdip_ctrl_step(self._buf, k, b, None))

    def stop(self, k: int, reason: str) -> None:
        """A fault found outside the controller at step k (rdip_ctrl_stop)."""
        if self._pub.fault.reason == 0:
            self._stop_reason = reason
        self._lib.rdip_ctrl_stop(self._buf, k)

    @property
    def mode(self) -> str:
        return MODES[self._pub.mode]

    @property
    def drive_enabled(self) -> bool:
        return bool(self._pub.drive_enabled)

    @property
    def x_est(self) -> np.ndarray:
        return self._x_est.astype(float)

    @property
    def x_ref(self) -> np.ndarray:
        return self._x_ref.astype(float)

    @property
    def phase_label(self) -> str:
        return self.label(self._pub.phase)

    def label(self, i: int) -> str:
        """Phase i's label, as rdip.feedback.schedule.Phase.label."""
        p = self._phases[i]
        return f"hold EP{p.ep}" if PHASE_KINDS[p.kind] == "hold" else f"transition {p.transition}"

    @property
    def fault_reason(self) -> str | None:
        f = self._pub.fault
        return None if f.reason == 0 else self._reason(f)

    @property
    def fault(self) -> FaultRecord | None:
        f = self._pub.fault
        if f.reason == 0:
            return None
        sources = ["dead reckoning" if f.rate_source else "theta encoder"]
        for _ in range(f.rate_switches):  # the two alternate
            reckoned = sources[-1] == "dead reckoning"
            sources.append("theta encoder again" if reckoned else "dead reckoning")
        return FaultRecord(
            step=f.step,
            reason=self._reason(f),
            phase=self.label(f.phase),
            u_max=float(f.u_max),
            theta_limit=float(f.theta_limit),
            brake_start=f.brake_start,
            arm_rate=", then ".join(sources),
            arm_rate_at_fault=float(f.rate_at_fault),
            at_rest=None if f.at_rest < 0 else f.at_rest,
        )

    def _reason(self, f) -> str:
        """The Python supervisor's sentence for the C fault record."""
        pub, ph = self._pub, self._phases[f.phase]
        return fault_sentence(
            f, self.label(f.phase), float(ph.theta_max), float(ph.u_max), float(pub.theta_margin),
            float(pub.neighbourhood), self._stop_reason,
        )  # fmt: skip


def fault_sentence(
    f, label: str, theta_max: float, u_max: float, theta_margin: float, neighbourhood: float,
    stop_reason: str | None = None,
) -> str:  # fmt: skip
    """The Python supervisor's sentence for a C fault record `f` (rdip_fault_t: reason, detail,
    samples, value) in phase `label`, with the phase's limits and the controller's settings (the
    gates it applied are in the record)."""
    v, why = [float(x) for x in f.value], FAULT_NAMES[f.reason]
    limit = f"the limit {theta_max:g} rad + margin {theta_margin:g} rad"
    if why == "theta":
        return f"{label}: |theta| = {v[0]:.3f} rad exceeds {limit}"
    if why == "theta_stop":
        return (
            f"{label}: the arm (theta = {v[0]:.3f} rad at {v[1]:.2f} rad/s) could not be "
            f"braked at {u_max:g} rad/s^2 before |theta| = {v[2]:.3f} rad, beyond {limit}"
        )
    if why == "pendulum":
        which = "pendulum 1 (alpha)" if f.detail == 1 else "pendulum 2 (beta)"
        return f"{label}: {which} is {v[0]:.2f} rad from its reference (> {neighbourhood:g} rad)"
    if why == "encoder":
        i = f.detail
        return (
            f"{label}: the {ENCODER_NAMES[i]} encoder reads {v[0]:.0f} counts from the "
            f"estimator's prediction on {f.samples} samples running (gate "
            f"{float(np.sqrt(v[1])):.0f} counts of {ENCODER_CPR[i]} CPR): an encoder fault "
            "or a model far off"
        )
    if why == "frozen":
        return (
            f"{label}: the theta encoder reading has not changed for {f.detail} samples "
            f"while the commands applied since would have turned the arm by {v[0]:+.3f} "
            f"rad, to {v[1]:+.2f} rad/s: a frozen encoder"
        )
    if why == "drive":
        return drive_sentence(label, v[0], v[1], f.detail, v[2])
    return stop_reason or f"{label}: stopped from outside the controller"
