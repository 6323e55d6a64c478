"""Recorded encoder angles: the CSV format, its validation, and the arm input taken from it.

Format: a CSV file with the header `t,theta,alpha,beta` (any column order; `beta` optional for a
single-pendulum recording; other columns are ignored, but one that looks like a misspelling of
these is refused; lines starting with `#` are comments).
Units: t in seconds, angles in radians with the conventions of docs/reference/model.md (alpha from the upward
vertical, so a hanging pendulum reads about -pi; beta relative to pendulum 1). With `cpr` the
angle columns are integer encoder counts instead, converted as angle = 2 pi count / CPR.

Every problem is reported as a `RecordingError` (an RdipError) naming the file, line and column.
"""

from __future__ import annotations

import csv
import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.hardware import ENCODER_CPR

ANGLES = ("theta", "alpha", "beta")
MIN_SAMPLES = 100
# The finest sampling a recording may have: 100 kHz, a hundred times the rig's rate (a finer step
# means t is not in seconds).
MIN_STEP = 1e-5  # s
# An experiment for identification moves the pendulum it identifies by more than this many
# encoder counts peak to peak (a still pendulum reads within a count or two).
MIN_MOTION_COUNTS = 5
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
    """Numeric columns of a headed CSV: {name: (K,) array}, with line numbers in every error.

    A UTF-8 byte-order mark (a spreadsheet's "CSV UTF-8" export) is accepted. A file separated
    by semicolons or tabs, or with decimal commas (a spreadsheet in a European locale), a file
    without a header line and a header with a repeated name are each refused by name."""
    from rdip.core.fileio import DATA_LIMIT, read_input

    path = Path(path)
    raw = read_input(path, RecordingError, "CSV file", DATA_LIMIT)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a text (UTF-8) CSV file") from None
    want = ",".join(required) + "".join(f"[,{o}]" for o in optional)
    if "\x00" in text:
        raise RecordingError(f"{path}: contains NUL bytes: not a text CSV file (expected {want})")
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise RecordingError(
            f"{path}: empty: no header and no data (expected a header line {want}, then one "
            "line of numbers per sample)"
        )
    try:
        rows = list(csv.reader([ln for _, ln in lines]))
    except csv.Error as e:
        raise RecordingError(f"{path}: not readable as CSV ({e})") from None
    header = [h.strip() for h in rows[0]]
    first = lines[0][0]
    _check_separator(path, header, lines, required, want)
    if all(_is_number(h) for h in header):
        raise RecordingError(
            f"{path}: line {first}: no header line: the first line is already numbers "
            f"({_clip(lines[0][1])}); add the header {want} above the data"
        )
    for name in required:
        if name not in header:
            raise RecordingError(
                f"{path}: line {first}: missing column '{name}' (header is "
                f"{_clip(','.join(header))}; expected {want})"
            )
    known = (*required, *optional)
    for h in header:
        near = difflib.get_close_matches(h.lower(), [k for k in known if k not in header], 1, 0.75)
        if h not in known and near:  # a misspelt column would be ignored: say so instead
            raise RecordingError(
                f"{path}: line {first}: column '{h}' is none of {', '.join(known)} (did you "
                f"mean '{near[0]}'? other columns are ignored)"
            )
    repeated = sorted({h for h in header if header.count(h) > 1 and h in known})
    if repeated:
        raise RecordingError(
            f"{path}: line {first}: column '{repeated[0]}' appears more than once in the header"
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
            if not cell:
                raise RecordingError(f"{path}: line {lineno}: {n} is empty (expected a number)")
            try:
                v = float(cell)
            except ValueError:
                hint = (
                    " (a decimal comma? rdip needs decimal points: 0.5, not 0,5)"
                    if _DECIMAL_COMMA.fullmatch(cell)
                    else ""
                )
                raise RecordingError(
                    f"{path}: line {lineno}: {n} = {_clip(cell)!r} is not a number{hint}"
                ) from None
            if not math.isfinite(v):
                raise RecordingError(
                    f"{path}: line {lineno}: {n} is {_clip(cell)} (NaN or infinite; every "
                    "sample must be a finite number)"
                )
            data[n][k] = v
    return data, [lines[k + 1][0] for k in range(len(rows) - 1)]


# separator: (its name, where such files come from)
_SEPARATORS = {
    ";": ("semicolons", "a spreadsheet's CSV export in a decimal-comma locale?"),
    "\t": ("tabs", "a spreadsheet's tab-separated text export?"),
    " ": ("spaces", "a plain-text table?"),
}
_DECIMAL_COMMA = re.compile(r"[-+]?\d+,\d+")


def _check_separator(path, header, lines, required, want) -> None:
    """Refuse a file whose first line splits into more fields at ';' or a tab than at commas,
    or is one field that names the columns when split at spaces."""
    raw = lines[0][1].strip()
    for sep, (what, origin) in _SEPARATORS.items():
        fields = [h.strip() for h in raw.split(sep) if h.strip()]
        if sep == " " and not (len(header) == 1 and set(required) <= set(fields)):
            continue
        if len(fields) > len(header):
            sample = lines[1][1] if len(lines) > 1 and fields[0] in required else raw
            commas = any(_DECIMAL_COMMA.fullmatch(c.strip()) for c in sample.split(sep))
            raise RecordingError(
                f"{path}: line {lines[0][0]}: the columns are separated by {what}"
                + (" and the numbers have decimal commas" if commas else "")
                + f" ({origin}); rdip reads comma-separated "
                f"values with decimal points: a header {want}, then lines like 0.001,0,-3.1416"
            )


def _clip(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def check_time(path, t: np.ndarray, linenos: list[int]) -> None:
    """Strictly increasing, uniform up to jitter, no gaps, in seconds."""
    if t.size == 0:
        raise RecordingError(
            f"{path}: a header but no data lines; at least {MIN_SAMPLES} samples are needed"
        )
    if t.size < MIN_SAMPLES:
        what = "1 sample" if t.size == 1 else f"{t.size} samples"
        raise RecordingError(f"{path}: only {what}; at least {MIN_SAMPLES} are needed")
    with np.errstate(all="ignore"):  # differences of values near the float limit overflow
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
    if step < MIN_STEP:
        raise RecordingError(
            f"{path}: the time step is {step:.3g} s ({1 / step if step > 0 else math.inf:.3g} "
            f"Hz, finer than {MIN_STEP:g} s): t must be in seconds"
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
            if np.abs(v).max() > MAX_ANGLE:
                k = int(np.argmax(np.abs(v)))
                raise RecordingError(
                    f"{path}: line {linenos[k]}: {name} = {data[name][k]:g} counts is "
                    f"{v[k]:.4g} rad at {cpr[i]} CPR, more than two turns (wrong --cpr?)"
                )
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
    measured from the upward vertical, docs/reference/model.md); a recording centred on 0 was zeroed
    hanging and is refused with the fix."""
    centre = float(np.mean(rec.alpha))
    if abs(math.remainder(centre, 2 * math.pi)) < 1.0:
        raise RecordingError(
            f"{rec.source}: alpha swings about {centre:.3g} rad, but rdip measures alpha from "
            "the upward vertical (a hanging pendulum reads -pi); subtract pi from alpha (or "
            "4096 counts at 8192 CPR)"
        )


def check_motion(rec: Recording, pendulum: int) -> None:
    """The pendulum to identify must move: alpha (pendulum 1) or beta (pendulum 2) must span
    more than MIN_MOTION_COUNTS encoder counts, else there is nothing to fit."""
    name, i = ("alpha", 1) if pendulum == 1 else ("beta", 2)
    v = rec.angles((name,))[:, 0]
    span = float(np.ptp(v))
    counts = span / rec.resolution[i]
    if counts <= MIN_MOTION_COUNTS:
        raise RecordingError(
            f"{rec.source}: {name} never moves more than {counts:.0f} encoder count(s) "
            f"({span:.2g} rad peak to peak): pendulum {pendulum} did not swing, so there is "
            "nothing to identify; deflect it and release it (free decay) or drive the arm with "
            "`rdip excite`, and record again"
        )


def write_recording(path: str | Path, rec: Recording, comment: str = "") -> None:
    """Write a recording in the format read_recording accepts (radians, atomically). Refuses
    NaN or infinite samples (a diverged simulation), which no reader would accept."""
    from rdip.core.fileio import atomic_write_text

    cols = ["t", "theta", "alpha"] + (["beta"] if rec.beta is not None else [])
    arrays = [rec.t, rec.theta, rec.alpha] + ([rec.beta] if rec.beta is not None else [])
    for name, a in zip(cols, arrays, strict=True):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise RecordingError(
                f"{path}: not written: {name} is {a[bad[0]]} at t = {rec.t[bad[0]]:.4g} s "
                f"({bad.size} non-finite sample(s)); the simulation diverged"
            )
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
