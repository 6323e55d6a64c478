"""The tracking gains cache: one transition's time-varying LQ gains stored by what they were
computed from, so that `rdip run`, `rdip hil` and the exports do not integrate the same Riccati
equations again (the continuous DRE of the 12 transitions took ~4 s of a run's 6.5 s of gains).

The key is the SHA-256 of everything `rdip.feedback.tracking.tracking_gains` reads: the
trajectory's knots (kind, t, x, u, u_mid: their bytes), the parameters' hash, the terminal
weights H_c and H_d, Q, R, dt, whether the continuous gains are wanted, and the rdip version. So
a changed input can never take a stale entry. An entry is one file `GAINS/KEY.SHA.npz` (NumPy's
archive, read without pickle), SHA the SHA-256 of its own bytes: written to a temporary name and
renamed into place (a reader sees the whole file or none), checked on every read (the checksum,
every array present with its shape for the trajectory's duration, every value finite). A file
that fails a check is removed and the gains are computed again; a folder that cannot be written
means no caching, never an error. GAINS is `gains/` in the solve cache folder.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from rdip._version import __version__
from rdip.feedback.tracking import TrackingGains

FOLDER = "gains"
_FIELDS = ("t", "K_d", "Ad", "Bd", "P_d_max_eig", "K_c", "P_c_max_eig")


def _digest(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()


def job_key(job: tuple) -> str:
    """The content key of one tracking job (rdip.design.apply's job tuple:
    (trajectory, params, H_c, H_d, continuous, Q, R, dt))."""
    traj, params, H_c, H_d, continuous, Q, R, dt = job
    payload = {
        "kind": traj.kind,
        "t": _digest(traj.t),
        "x": _digest(traj.x),
        "u": _digest(traj.u),
        "u_mid": None if traj.u_mid is None else _digest(traj.u_mid),
        "params": params.content_hash(),
        "H_c": _digest(H_c),
        "H_d": _digest(H_d),
        "Q": _digest(Q),
        "R": _digest(R),
        "dt": float(dt),
        "continuous": bool(continuous),
        "rdip": __version__,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:24]


def _expected(M: int, continuous: bool) -> dict:
    shapes = {
        "t": (M + 1,),
        "K_d": (M, 7),
        "Ad": (M, 7, 7),
        "Bd": (M, 7),
        "P_d_max_eig": (M + 1,),
    }
    if continuous:
        shapes |= {"K_c": (M + 1, 7), "P_c_max_eig": (M + 1,)}
    return shapes


def lookup(root: Path | None, job: tuple) -> TrackingGains | None:
    """The cached gains of `job`, or None (no cache, no entry, or an entry that fails a check:
    then it is removed)."""
    if root is None:
        return None
    folder = Path(root) / FOLDER
    key = job_key(job)
    try:
        names = [n for n in os.listdir(folder) if n.startswith(key + ".") and n.endswith(".npz")]
    except OSError:
        return None
    for name in names:
        path = folder / name
        try:
            data = path.read_bytes()
            if hashlib.sha256(data).hexdigest()[:16] != name.split(".")[1]:
                raise ValueError("checksum")
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: np.array(z[k]) for k in z.files}
            dt = float(arrays.pop("dt"))
            M = arrays["K_d"].shape[0]
            want = _expected(M, bool(job[4]))
            if set(arrays) != set(want) or any(arrays[k].shape != s for k, s in want.items()):
                raise ValueError("layout")
            if not all(np.all(np.isfinite(a)) for a in arrays.values()) or dt != float(job[7]):
                raise ValueError("values")
        except (OSError, ValueError, KeyError, EOFError):
            _remove(path)
            continue
        return TrackingGains(
            dt,
            arrays["t"],
            arrays["K_d"],
            arrays["Ad"],
            arrays["Bd"],
            arrays["P_d_max_eig"],
            arrays.get("K_c"),
            arrays.get("P_c_max_eig"),
        )
    return None


def store(root: Path | None, job: tuple, gains: TrackingGains) -> None:
    """Store `gains` as the entry of `job`; a failure (a read-only cache) is silent: the gains
    are then computed again next time."""
    if root is None:
        return
    folder = Path(root) / FOLDER
    arrays = {k: getattr(gains, k) for k in _FIELDS if getattr(gains, k) is not None}
    buf = io.BytesIO()
    np.savez(buf, dt=np.array(gains.dt), **arrays)
    data = buf.getvalue()
    name = f"{job_key(job)}.{hashlib.sha256(data).hexdigest()[:16]}.npz"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".", suffix=".partial")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, folder / name)
        finally:
            _remove(Path(tmp))
    except OSError:
        return


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass
