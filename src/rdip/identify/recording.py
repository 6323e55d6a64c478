"""Recorded encoder angles: the CSV format, its validation, and the arm input taken from it.

Format: a CSV file with the header `t,theta,alpha,beta` (any column order; `beta` optional for a
single-pendulum recording; other columns are ignored; lines starting with `#` are comments).
Units: t in seconds, angles in radians with the conventions of docs/model.md (alpha from the upward
vertical, so a hanging pendulum reads about -pi; beta relative to pendulum 1). With `cpr` the
angle columns are integer encoder counts instead, converted as angle = 2 pi count / CPR.

Every problem is reported as a `RecordingError` (an RdipError) naming the file, line and column.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.hardware import ENCODER_CPR

ANGLES = ("theta", "alpha", "beta")
MIN_SAMPLES = 100
# No identification experiment turns a pendulum or the arm by more than two revolutions; larger
# values are degrees or counts.
MAX_ANGLE = 4 * math.pi


class RecordingError(RdipError, ValueError):
    """A recording (or command sequence) file is unusable; the message says where and why."""


@dataclass(frozen=True)
class Recording:
    """Sampled encoder angles. t (K,) [s] from 0; theta, alpha (K,) [rad]; beta (K,) or None.
    `resolution`: angle step [rad] of (theta, alpha, beta) (the encoders' 2 pi / CPR)."""

    t: np.ndarray
    theta: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray | None
    source: str = "recording"
    resolution: tuple[float, float, float] = tuple(2 * math.pi / c for c in ENCODER_CPR)

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def angles(self, names: tuple[str, ...]) -> np.ndarray:
        """The named angle columns as (K, len(names))."""
        cols = []
        for n in names:
            v = getattr(self, n)
            if v is None:
                raise RecordingError(f"{self.source}: no '{n}' column (needed here)")
            cols.append(v)
        return np.column_stack(cols)


def parse_cpr(text: str | None) -> tuple[int, int, int] | None:
    """'20000,8192,4096' -> (20000, 8192, 4096); None -> None."""
    if text is None:
        return None
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise RecordingError(
            f"--cpr must be three integers THETA,ALPHA,BETA, got {text!r}"
        ) from None
    if len(vals) != 3 or min(vals) <= 0:
        raise RecordingError(
            f"--cpr must be three positive integers THETA,ALPHA,BETA, got {text!r}"
        )
    return vals  # type: ignore[return-value]


def read_table(path: Path, required: tuple[str, ...], optional: tuple[str, ...] = ()):
    """Numeric columns of a headed CSV: {name: (K,) array}, with line numbers in every error."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise RecordingError(f"{path}: no such file") from None
    except OSError as e:
        raise RecordingError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a text (UTF-8) CSV file") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise RecordingError(f"{path}: empty (expected a header {','.join(required + optional)})")
    rows = list(csv.reader([ln for _, ln in lines]))
    header = [h.strip() for h in rows[0]]
    want = ",".join(required) + "".join(f"[,{o}]" for o in optional)
    if len(set(header)) != len(header):
        raise RecordingError(f"{path}: line {lines[0][0]}: repeated column name in the header")
    for name in required:
        if name not in header:
            if all(_is_number(h) for h in header):
                raise RecordingError(f"{path}: no header line (the first line must be {want})")
            raise RecordingError(
                f"{path}: missing column '{name}' (header is {','.join(header)}; expected {want})"
            )
    use = [n for n in (*required, *optional) if n in header]
    idx = {n: header.index(n) for n in use}
    data = {n: np.empty(len(rows) - 1) for n in use}
    for k, row in enumerate(rows[1:]):
        lineno = lines[k + 1][0]
        if len(row) != len(header):
            raise RecordingError(
                f"{path}: line {lineno}: {len(row)} fields, the header has {len(header)}"
            )
        for n in use:
            cell = row[idx[n]].strip()
            try:
                v = float(cell)
            except ValueError:
                raise RecordingError(
                    f"{path}: line {lineno}: {n} = {cell!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise RecordingError(f"{path}: line {lineno}: {n} is {cell} (NaN or infinite)")
            data[n][k] = v
    return data, [lines[k + 1][0] for k in range(len(rows) - 1)]


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def check_time(path, t: np.ndarray, linenos: list[int]) -> None:
    """Strictly increasing, uniform up to jitter, no gaps, in seconds."""
    if t.size < MIN_SAMPLES:
        raise RecordingError(f"{path}: only {t.size} samples; at least {MIN_SAMPLES} are needed")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = bad[0] + 1
        raise RecordingError(
            f"{path}: line {linenos[k]}: time is not increasing (t = {t[k]:.6g} s after "
            f"{t[k - 1]:.6g} s)"
        )
    step = float(np.median(dt))
    if step >= 0.5:
        raise RecordingError(
            f"{path}: the time step is {step:g}: t looks like milliseconds (it must be seconds)"
        )
    if step > 0.01:
        raise RecordingError(
            f"{path}: the time step {step:g} s is too coarse for the pendulum; record at 100 Hz "
            "or faster (the rig runs at 1 kHz)"
        )
    gaps = np.flatnonzero(dt > 1.5 * step)
    if gaps.size:
        k = gaps[0] + 1
        raise RecordingError(
            f"{path}: line {linenos[k]}: a gap of {dt[k - 1]:.4g} s before t = {t[k]:.6g} s "
            f"(the sampling interval is {step:.4g} s elsewhere); {gaps.size} gap(s) in all. "
            "Record without interruptions or cut the file at the gap"
        )
    jitter = np.flatnonzero(dt < 0.5 * step)
    if jitter.size:
        k = jitter[0] + 1
        raise RecordingError(
            f"{path}: line {linenos[k]}: irregular sampling ({dt[k - 1]:.4g} s between samples, "
            f"{step:.4g} s elsewhere)"
        )


def read_recording(path: str | Path, cpr: tuple[int, int, int] | None = None) -> Recording:
    """Read and validate a recording (module docstring). `cpr`: the columns are encoder counts
    of encoders with these counts per revolution (theta, alpha, beta)."""
    path = Path(path)
    data, linenos = read_table(path, ("t", "theta", "alpha"), ("beta",))
    t = data["t"]
    check_time(path, t, linenos)
    resolution = tuple(2 * math.pi / c for c in (cpr or ENCODER_CPR))
    out = {}
    for i, name in enumerate(ANGLES):
        if name not in data:
            continue
        v = data[name]
        if cpr is not None:
            frac = np.abs(v - np.round(v))
            if frac.max() > 1e-6:
                k = int(np.argmax(frac))
                raise RecordingError(
                    f"{path}: line {linenos[k]}: {name} = {v[k]:g} is not a whole count, but "
                    "--cpr says the angles are encoder counts (omit --cpr for radians)"
                )
            v = v * resolution[i]
        elif np.abs(v).max() > MAX_ANGLE:
            k = int(np.argmax(np.abs(v)))
            raise RecordingError(
                f"{path}: line {linenos[k]}: {name} = {v[k]:g} rad is more than two turns; the "
                "values look like degrees or encoder counts (angles must be radians; for counts "
                "pass --cpr)"
            )
        out[name] = v
    return Recording(
        t=t - t[0],
        theta=out["theta"],
        alpha=out["alpha"],
        beta=out.get("beta"),
        source=str(path),
        resolution=resolution,  # type: ignore[arg-type]
    )


def check_hanging(rec: Recording) -> None:
    """Identification experiments swing about the hanging position, alpha = -pi (alpha is
    measured from the upward vertical, docs/model.md); a recording centred on 0 was zeroed
    hanging and is refused with the fix."""
    centre = float(np.mean(rec.alpha))
    if abs(math.remainder(centre, 2 * math.pi)) < 1.0:
        raise RecordingError(
            f"{rec.source}: alpha swings about {centre:.3g} rad, but rdip measures alpha from "
            "the upward vertical (a hanging pendulum reads -pi); subtract pi from alpha (or "
            "4096 counts at 8192 CPR)"
        )


def write_recording(path: str | Path, rec: Recording, comment: str = "") -> None:
    """Write a recording in the format read_recording accepts (radians, atomically)."""
    from rdip.core.fileio import atomic_write_text

    cols = ["t", "theta", "alpha"] + (["beta"] if rec.beta is not None else [])
    arrays = [rec.t, rec.theta, rec.alpha] + ([rec.beta] if rec.beta is not None else [])
    lines = [f"# {ln}" for ln in comment.splitlines()] + [",".join(cols)]
    table = np.column_stack(arrays)
    lines += [",".join(f"{v:.10g}" for v in row) for row in table]
    atomic_write_text(Path(path), "\n".join(lines) + "\n")


def arm_motion_from_theta(
    t: np.ndarray, theta: np.ndarray, window: float = 0.081
) -> tuple[np.ndarray, np.ndarray]:
    """theta_dot and u = theta_ddot (K,) from recorded arm angles, by a Savitzky-Golay filter
    (local quartic least-squares fit over `window` seconds, uniform sampling assumed; the ends
    use the fit of the nearest full window)."""
    from scipy.signal import savgol_filter

    dt = float(np.median(np.diff(t)))
    n = max(7, int(round(window / dt)) | 1)
    n = min(n, theta.size if theta.size % 2 else theta.size - 1)
    thd = savgol_filter(theta, n, 4, deriv=1, delta=dt, mode="interp")
    u = savgol_filter(theta, n, 4, deriv=2, delta=dt, mode="interp")
    return thd, u
