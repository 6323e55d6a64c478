"""The gain files of a run folder, written and read here: each transition's TVLQR gains
(transition_KK_gains.csv, its sidecar .json and the continuous DRE gains
transition_KK_gains_continuous.csv) and the hold gains of every equilibrium (holds.json).
Their names: rdip.experiment.records.layout."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rdip.core.equilibria import equilibria, equilibrium_by_name
from rdip.core.model import STATE_NAMES
from rdip.core.params import Params
from rdip.experiment.records.layout import (
    HOLDS,
    PARAMS,
    RunFolderError,
    csv_text,
    gains_continuous_name,
    gains_name,
    gains_sidecar_name,
    is_int,
    is_num,
    json_text,
    read_object,
)
from rdip.feedforward import files as ff_files

if TYPE_CHECKING:
    from rdip.design.file import Design
    from rdip.feedback.hold import HoldGains
    from rdip.feedback.schedule import Schedule
    from rdip.feedback.tracking import TrackingGains

SIGN_CONVENTION = "u = u* - K (x - x*)"
HOLD_SIGN_CONVENTION = "u = -K (x - x_ep) (u* = 0 at an equilibrium)"
GAINS_HEADER = "t," + ",".join(f"K{i}" for i in range(1, 8))
HOLDS_FORMAT, HOLDS_FORMAT_VERSION = "rdip-holds", 1


@dataclass(frozen=True)
class StoredGains:
    """One transition's TVLQR gains: t (n,) [s], K (n, 7) discrete (row k over [t_k, t_k + dt));
    meta the sidecar; t_c (n+1,), K_c (n+1, 7) the continuous DRE gains or None."""

    number: int
    t: np.ndarray
    K: np.ndarray
    meta: dict
    t_c: np.ndarray | None = None
    K_c: np.ndarray | None = None


@dataclass(frozen=True)
class StoredHold:
    """The hold LQR at one equilibrium as the run designed it: u = -K (x - x_ep). K_d (7,)
    discrete at dt (what the controller runs), K_c (7,) continuous, Q (7, 7), R (1, 1);
    x_ep (7,) wrapped angles; `in_schedule`: the tour holds at this equilibrium."""

    name: str
    label: str
    index: int
    x_ep: np.ndarray
    K_d: np.ndarray
    K_c: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    dt: float
    in_schedule: bool


# ---- writing -----------------------------------------------------------------------------------


def tracking_files(number: int, g: TrackingGains, design: Design) -> dict[str, str]:
    """{file name: text} of transition `number`'s gains `g`, designed with `design`'s weights."""
    meta = {
        "transition": number,
        "sign_convention": SIGN_CONVENTION,
        "state_order": list(STATE_NAMES),
        "source": "discrete-time Riccati recursion on the exact 1 kHz ZOH "
        "discretisation; row k applies over [t_k, t_k + 1 ms)",
        "Q": list(design.tracking.q),
        "R": [design.tracking.r],
        "H": _terminal(design.tracking.terminal_scale),
        "dt_s": g.dt,
        "spikes": g.spikes(),
    }
    out = {
        gains_name(number): csv_text(GAINS_HEADER, [g.t[:-1], g.K_d]),
        gains_sidecar_name(number): json_text(meta),
    }
    if g.K_c is not None:
        out[gains_continuous_name(number)] = csv_text(GAINS_HEADER, [g.t, g.K_c])
    return out


def _terminal(scale: float) -> str:
    what = "discrete hold-LQR Riccati matrix at the target equilibrium"
    return what if scale == 1.0 else f"{scale:g} x the {what}"


def holds_text(
    holds: dict[str, HoldGains], schedule: Schedule, params: Params, design: Design
) -> str:
    """holds.json: every equilibrium, K_d from the schedule's hold phase where the tour holds
    there (what the controller ran), K_c from the hold gains, Q and R the design's."""
    ran = {ph.equilibrium.name: ph.K[0] for ph in schedule.phases if ph.kind == "hold"}
    records = []
    for ep in equilibria(2):
        h = holds[ep.name]
        records.append(
            {
                "name": ep.name,
                "label": ep.label,
                "index": ep.index,
                "in_schedule": ep.name in ran,
                "x_ep": ep.state.tolist(),
                "K_d": np.asarray(ran.get(ep.name, h.K_d[0]), dtype=float).tolist(),
                "K_c": h.K_c[0].tolist(),
                "Q": design.hold.Q.tolist(),
                "R": design.hold.R.tolist(),
                "dt_s": h.dt,
            }
        )
    doc = {
        "format": HOLDS_FORMAT,
        "format_version": HOLDS_FORMAT_VERSION,
        "sign_convention": HOLD_SIGN_CONVENTION,
        "state_order": list(STATE_NAMES),
        "params_hash": params.content_hash(),
        "holds": records,
    }
    return json_text(doc)


# ---- reading -----------------------------------------------------------------------------------


def _read_gains_csv(path: Path, optional: bool = False):
    if optional and not path.is_file():
        return None, None
    header, data = ff_files.read_numeric_csv(path, RunFolderError)
    if header != GAINS_HEADER or data.shape[1] != 8:
        raise RunFolderError(f"{path}: header must be '{GAINS_HEADER}'")
    if data.shape[0] < 1:
        raise RunFolderError(f"{path}: holds no gain rows")
    if not np.all(np.isfinite(data)):
        raise RunFolderError(f"{path}: contains NaN or inf")
    return data[:, 0], data[:, 1:]


def read_gains_sidecar(run_dir: Path, number: int) -> dict:
    """transition_KK_gains.json (weights, source, spikes), its sign convention, transition
    number and the types of what the readers use checked."""
    side = Path(run_dir) / gains_sidecar_name(number)
    meta = read_object(side)
    if meta.get("sign_convention") != SIGN_CONVENTION:
        raise RunFolderError(
            f"{side}: sign convention {meta.get('sign_convention')!r}, expected {SIGN_CONVENTION!r}"
        )
    if meta.get("transition") != number or not is_int(meta.get("transition")):
        raise RunFolderError(
            f"{side}: is the gains sidecar of transition {meta.get('transition')!r}, not of "
            f"transition {number} as its name says"
        )
    for key, n in (("Q", 7), ("R", 1)):
        v = meta.get(key)
        if v is not None and not (isinstance(v, list) and len(v) == n and all(map(is_num, v))):
            raise RunFolderError(f"{side}: field '{key}' must be a list of {n} finite numbers")
    dt = meta.get("dt_s")
    if dt is not None and not (is_num(dt) and dt > 0):
        raise RunFolderError(f"{side}: field 'dt_s' must be a number > 0")
    for key in ("source", "H"):
        if key in meta and not isinstance(meta[key], str):
            raise RunFolderError(f"{side}: field '{key}' must be a string")
    return meta


def read_gains(run_dir: Path, number: int) -> StoredGains:
    """The discrete gains, their sidecar (sign convention checked) and the continuous gains."""
    run_dir = Path(run_dir)
    t, K = _read_gains_csv(run_dir / gains_name(number))
    meta = read_gains_sidecar(run_dir, number)
    t_c, K_c = _read_gains_csv(run_dir / gains_continuous_name(number), optional=True)
    return StoredGains(number, t, K, meta, t_c, K_c)


_HOLD_SHAPES = {"x_ep": (7,), "K_d": (7,), "K_c": (7,), "Q": (7, 7), "R": (1, 1)}


def read_holds(run_dir: Path, params: Params | None = None) -> tuple[StoredHold, ...]:
    """holds.json, by equilibrium index. With `params`, refuse gains designed for others."""
    path = Path(run_dir) / HOLDS
    doc = read_object(
        path,
        "missing: this run folder was written by an older rdip that did not store the hold "
        "gains; run `rdip run --out DIR` again to write a complete run folder",
    )
    if doc.get("format") != HOLDS_FORMAT or doc.get("format_version") != HOLDS_FORMAT_VERSION:
        raise RunFolderError(f"{path}: not an {HOLDS_FORMAT} v{HOLDS_FORMAT_VERSION} file")
    if doc.get("sign_convention") != HOLD_SIGN_CONVENTION:
        raise RunFolderError(f"{path}: sign convention {doc.get('sign_convention')!r}")
    if params is not None and doc.get("params_hash") != params.content_hash():
        raise RunFolderError(
            f"{path}: designed for parameters {doc.get('params_hash')}, but {PARAMS} has "
            f"{params.content_hash()}"
        )
    try:
        holds = tuple(
            StoredHold(
                str(h["name"]),
                str(h["label"]),
                _index(h["index"]),
                np.array(h["x_ep"], dtype=float),
                np.array(h["K_d"], dtype=float),
                np.array(h["K_c"], dtype=float),
                np.array(h["Q"], dtype=float),
                np.atleast_2d(np.array(h["R"], dtype=float)),
                float(h["dt_s"]),
                _bool(h["in_schedule"]),
            )
            for h in doc["holds"]
        )
    except (KeyError, TypeError, ValueError, OverflowError) as e:
        raise RunFolderError(f"{path}: malformed hold entry ({e!r})") from None
    if [h.index for h in holds] != list(range(len(holds))):
        raise RunFolderError(f"{path}: the holds must be listed by equilibrium index 0, 1, ...")
    for h in holds:
        for key, shape in _HOLD_SHAPES.items():
            a = getattr(h, key)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise RunFolderError(
                    f"{path}: hold {h.name}: '{key}' must be {' x '.join(map(str, shape))} "
                    "finite numbers"
                )
        if not (math.isfinite(h.dt) and h.dt > 0):
            raise RunFolderError(f"{path}: hold {h.name}: 'dt_s' must be a number > 0")
        try:
            ep = equilibrium_by_name(h.name)
        except KeyError:
            raise RunFolderError(f"{path}: hold {h.name!r} is no equilibrium") from None
        if ep.index != h.index:
            raise RunFolderError(f"{path}: hold {h.name} listed at index {h.index}")
    return holds


def _index(v) -> int:
    if not is_int(v):
        raise TypeError(f"index {v!r} is not an integer")
    return v


def _bool(v) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"in_schedule {v!r} is not true or false")
    return v
