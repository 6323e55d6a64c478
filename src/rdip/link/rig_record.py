"""What the virtual rig records: the true-state log (`RigLog`, grown by `LogBuffer`, written by
`write_log` as .npz or .csv) and how a serve ended (`RigReport`)."""

from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from rdip.core.fileio import atomic_write_bytes, atomic_write_text
from rdip.core.model import STATE_NAMES

LOG_SUFFIXES = (".npz", ".csv")


@dataclass(frozen=True)
class RigLog:
    """Per sample k = 0..K-1: t = k period [s] (K,); x_true (K, 7) the true state when SAMPLE
    k was taken; counts (K, 3) the encoder counts it carried; u_applied (K,) the command it
    reported (applied over [t_(k-1), t_k)) [rad/s^2]; u_actual (K,) what the arm accelerated
    at (after the actuator lag) [rad/s^2]; status (K,) its ST_* bits."""

    t: np.ndarray
    x_true: np.ndarray
    counts: np.ndarray
    u_applied: np.ndarray
    u_actual: np.ndarray
    status: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


class LogBuffer:
    """A growing RigLog (doubling arrays: a long real-time run stays cheap per sample)."""

    def __init__(self, period: float, capacity: int = 4096):
        self.period = period
        self.n = 0
        self._x = np.empty((capacity, 7))
        self._c = np.empty((capacity, 3), dtype=np.int64)
        self._u = np.empty((capacity, 2))
        self._s = np.empty(capacity, dtype=np.uint16)

    def add(self, x, counts, u_applied: float, u_actual: float, status: int) -> None:
        if self.n == len(self._s):
            self._x, self._c, self._u, self._s = (
                np.concatenate([a, np.empty_like(a)]) for a in (self._x, self._c, self._u, self._s)
            )
        i = self.n
        self._x[i], self._c[i] = x, counts
        self._u[i] = u_applied, u_actual
        self._s[i] = status
        self.n += 1

    def log(self) -> RigLog:
        n = self.n
        return RigLog(
            np.arange(n) * self.period,
            self._x[:n].copy(),
            self._c[:n].copy(),
            self._u[:n, 0].copy(),
            self._u[:n, 1].copy(),
            self._s[:n].copy(),
        )


def write_log(path: Path, log: RigLog) -> None:
    """The log as .npz (the RigLog's arrays by name) or .csv (t, the 7 states, 3 counts,
    u_applied, u_actual, status; one row per sample), written atomically."""
    path = Path(path)
    if path.suffix == ".npz":
        buf = io.BytesIO()
        np.savez(buf, **{f.name: getattr(log, f.name) for f in fields(log)})
        atomic_write_bytes(path, buf.getvalue())
        return
    if path.suffix != ".csv":
        raise ValueError(f"{path}: expected a .npz or .csv log file")
    head = ["t", *STATE_NAMES, "count_theta", "count_alpha", "count_beta"]
    head += ["u_applied", "u_actual", "status"]
    lines = [",".join(head)]
    for i in range(len(log)):
        row = [repr(float(log.t[i])), *(repr(float(v)) for v in log.x_true[i])]
        row += [str(int(c)) for c in log.counts[i]]
        row += [repr(float(log.u_applied[i])), repr(float(log.u_actual[i])), str(log.status[i])]
        lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")


@dataclass
class RigReport:
    """How a `serve()` ended: exit_code (see the module docstring) and a one-line reason;
    counters; `ticks` the real-time lateness figures (rdip.link.rig_clock.TickStats, us; None
    if the rig never ran in real time); `stop` the latched stop (kind watchdog | limit |
    brake, reason, sample, t_s, rest_sample, rest_t_s) or None; `log` the true-state log."""

    exit_code: int
    reason: str
    lockstep: bool
    samples: int = 0
    commands: int = 0  # valid commands (an invalid one counts as a bad frame)
    missed: int = 0
    bad_frames: int = 0
    overruns: int = 0
    send_failures: int = 0  # frames the link did not take (a UDP error, a full pty)
    realtime_from: int | None = None  # lockstep: the sample from which the rig ran in real time
    verdict: int | None = None
    ticks: dict | None = None
    stop: dict | None = None
    wall_s: float = 0.0
    log: RigLog | None = None

    def stats(self) -> dict:
        """Everything but the log, JSON-friendly."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "log"}

    def stats_line(self) -> str:
        t = self.ticks or {}
        late = f", late p99 {t['late_p99_us']:g} us, max {t['late_max_us']:g} us" if t else ""
        return (
            f"{self.samples} samples, {self.commands} commands received, {self.missed} missed, "
            f"{self.bad_frames} bad frames, {self.overruns} deadline overruns{late}"
        )
