"""Experiments to record: arm command sequences that excite the pendulums, at the 1 kHz rate.

Each experiment is a sequence of arm accelerations u_k [rad/s^2] held over [k dt, (k+1) dt)
(the rig's sample-and-hold; dt = 1 ms), starting and ending with the arm at rest:

    free-decay  u = 0: hold the arm still; deflect the pendulum by hand and release it at t = 0
    sine        theta(t) = A e(t) sin(2 pi f t)
    chirp       theta(t) = A e(t) sin(phi(t)), phi' = 2 pi (f0 + (f1 - f0) t / T_exc)

e(t) is a C2 quintic ramp 0 -> 1 over `ramp` seconds at each end, so theta, theta_dot and u all
start from zero. u_k is the exact theta'' at the middle of sample k; the arm motion the rig
performs (`theta`, `theta_dot`) is the exact double integral of the held u_k. After the excitation
the arm rests for `settle` seconds (free decay of the pendulum, also recorded).

The command file (`write_commands`) is a CSV `t,u` with `#` comment lines describing the
experiment; `read_commands` reads it back for `rdip identify --input`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.feedforward.catalogue import U_MAX
from rdip.identify.recording import RecordingError, check_time, read_table

# What an experiment may be: at most an hour (3.6 million commands at 1 kHz), frequencies up to
# a tenth of the sample rate (10 commands per period), the arm's acceleration in a command file
# within the catalogue's physically meaningful bound.
MAX_DURATION = 3600.0  # s
MAX_FREQUENCY = 0.1 / SAMPLE_PERIOD  # Hz
MAX_COMMAND = U_MAX  # rad/s^2


@dataclass(frozen=True)
class ArmLimits:
    """Rig limits the commands must respect (defaults: the tightest of the paper's catalogue)."""

    theta_max: float = 1.5  # rad
    theta_dot_max: float = 7.0  # rad/s
    u_max: float = 50.0  # rad/s^2


@dataclass(frozen=True)
class Excitation:
    """A command sequence. t, u, theta, theta_dot: (K,) [s, rad/s^2, rad, rad/s], t = k dt;
    u[k] is held over [t_k, t_k + dt). `settings` records how it was made."""

    kind: str
    t: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    settings: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def limit_use(self, limits: ArmLimits) -> dict[str, float]:
        """Peak |theta|, |theta_dot|, |u| as a percentage of the limits."""
        return {
            "theta": 100 * float(np.abs(self.theta).max()) / limits.theta_max,
            "theta_dot": 100 * float(np.abs(self.theta_dot).max()) / limits.theta_dot_max,
            "u": 100 * float(np.abs(self.u).max()) / limits.u_max,
        }

    def check(self, limits: ArmLimits) -> None:
        """Raise RecordingError naming every limit the motion exceeds."""
        use = self.limit_use(limits)
        over = [f"{k} at {v:.0f} % of its limit" for k, v in use.items() if v > 100]
        if over:
            scale = 100 / max(use.values())
            raise RecordingError(
                f"{self.kind} excitation exceeds the rig's limits: {', '.join(over)} "
                f"(limits theta {limits.theta_max:g} rad, theta_dot {limits.theta_dot_max:g} "
                f"rad/s, u {limits.u_max:g} rad/s^2); reduce the amplitude by a factor "
                f"{scale:.2f} or lower the frequency"
            )


def _smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 0 -> 1 on [0, 1] with zero first and second derivatives at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


def _envelope(t: np.ndarray, T: float, ramp: float):
    up, up1, up2 = _smoothstep(t / ramp)
    dn, dn1, dn2 = _smoothstep((T - t) / ramp)
    e = up * dn
    e1 = up1 / ramp * dn - up * dn1 / ramp
    e2 = up2 / ramp**2 * dn - 2 * up1 * dn1 / ramp**2 + up * dn2 / ramp**2
    return e, e1, e2


def _grid(duration: float) -> np.ndarray:
    if not 0 < duration <= MAX_DURATION:
        raise RecordingError(f"the duration must be in (0, {MAX_DURATION:g}] s, got {duration}")
    return np.arange(int(round(duration / SAMPLE_PERIOD)) + 1) * SAMPLE_PERIOD


def _held(kind: str, t: np.ndarray, u: np.ndarray, settings: dict) -> Excitation:
    """Exact arm motion under u held per sample (u[-1] is not applied: the record ends)."""
    thd = np.concatenate([[0.0], np.cumsum(u[:-1] * SAMPLE_PERIOD)])
    theta = np.concatenate(
        [[0.0], np.cumsum(thd[:-1] * SAMPLE_PERIOD + u[:-1] * SAMPLE_PERIOD**2 / 2)]
    )
    return Excitation(kind, t, u, theta, thd, settings)


def _sinusoidal(kind, amplitude, f0, f1, duration, ramp, settle) -> Excitation:
    if not 0 < duration <= MAX_DURATION:
        raise RecordingError(f"the duration must be in (0, {MAX_DURATION:g}] s, got {duration}")
    if not (amplitude > 0 and math.isfinite(amplitude)):
        raise RecordingError(f"the amplitude must be a finite number > 0 rad, got {amplitude}")
    if not (0 < f0 <= MAX_FREQUENCY and 0 < f1 <= MAX_FREQUENCY):
        raise RecordingError(
            f"the frequencies must be in (0, {MAX_FREQUENCY:g}] Hz, got {f0:g} and {f1:g}"
        )
    if not 0 < 2 * ramp <= duration:
        raise RecordingError(
            f"the ramp must be > 0 s and at most half the duration ({duration:g} s), got {ramp} s"
        )
    if not 0 <= settle <= MAX_DURATION:
        raise RecordingError(f"the settle time must be in [0, {MAX_DURATION:g}] s, got {settle}")
    t = _grid(duration + settle)
    tm = np.minimum(t + SAMPLE_PERIOD / 2, duration)  # u_k = theta''(middle of sample k)
    e, e1, e2 = _envelope(tm, duration, ramp)
    w0, w1 = 2 * math.pi * f0, 2 * math.pi * f1
    phi = w0 * tm + (w1 - w0) * tm**2 / (2 * duration)
    dphi = w0 + (w1 - w0) * tm / duration
    ddphi = (w1 - w0) / duration
    s, c = np.sin(phi), np.cos(phi)
    u = amplitude * (e2 * s + 2 * e1 * dphi * c + e * (ddphi * c - dphi**2 * s))
    u[t + SAMPLE_PERIOD / 2 > duration] = 0.0
    settings = {
        "amplitude_rad": amplitude,
        "f0_hz": f0,
        "f1_hz": f1,
        "excitation_s": duration,
        "ramp_s": ramp,
        "settle_s": settle,
    }
    return _held(kind, t, u, settings)


def free_decay(duration: float) -> Excitation:
    """Arm held at rest for `duration` s; the pendulum is released from a deflection at t = 0."""
    t = _grid(duration)
    return _held("free-decay", t, np.zeros_like(t), {"duration_s": duration})


def sine(
    amplitude: float, frequency: float, duration: float, ramp: float = 1.0, settle: float = 0.0
) -> Excitation:
    """theta = A e(t) sin(2 pi f t) [rad, Hz, s]; then `settle` s at rest."""
    return _sinusoidal("sine", amplitude, frequency, frequency, duration, ramp, settle)


def chirp(
    amplitude: float,
    f0: float,
    f1: float,
    duration: float,
    ramp: float = 1.0,
    settle: float = 0.0,
) -> Excitation:
    """Linear chirp of the arm angle from f0 to f1 [Hz] with amplitude A [rad]."""
    return _sinusoidal("chirp", amplitude, f0, f1, duration, ramp, settle)


def write_commands(path: str | Path, exc: Excitation, limits: ArmLimits | None = None) -> None:
    """CSV `t,u` at 1 kHz with the experiment described in `#` comment lines (atomic)."""
    from rdip.core.fileio import atomic_write_text

    lines = [
        f"# rdip excitation: {exc.kind}, {exc.duration:g} s at {1 / SAMPLE_PERIOD:g} Hz",
        "# u [rad/s^2] is the arm acceleration held from t to t + 1 ms; the arm starts at rest",
        "# settings: " + ", ".join(f"{k}={v:g}" for k, v in exc.settings.items()),
    ]
    if limits is not None:
        use = exc.limit_use(limits)
        lines.append("# limit use [%]: " + ", ".join(f"{k} {v:.1f}" for k, v in use.items()))
    if exc.kind == "free-decay":
        lines.append("# deflect pendulum 1 (arm at rest) and release it when the record starts")
    lines.append("t,u")
    lines += [f"{t:.6f},{u:.10g}" for t, u in zip(exc.t, exc.u, strict=True)]
    atomic_write_text(Path(path), "\n".join(lines) + "\n")


def read_commands(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(t, u) of a command file (t from 0 [s], u [rad/s^2] held per sample, |u| <= MAX_COMMAND)."""
    data, linenos = read_table(Path(path), ("t", "u"))
    check_time(path, data["t"], linenos)
    u = data["u"]
    big = np.flatnonzero(np.abs(u) > MAX_COMMAND)
    if big.size:
        k = int(big[0])
        raise RecordingError(
            f"{path}: line {linenos[k]}: u = {u[k]:g} rad/s^2 is beyond any arm "
            f"(|u| <= {MAX_COMMAND:g} rad/s^2)"
        )
    return data["t"] - data["t"][0], u
