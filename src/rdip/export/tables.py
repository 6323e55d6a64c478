"""Read a finished run folder (written by `rdip run --out DIR`) into the tables a real-time
controller runs; every export format writes these same tables.

Sources: `params.toml` (the controller's model; the hold LQR gains are recomputed from it with
`rdip.feedback.hold.design_hold`), `transition_KK.csv` + `.json` (feedforward x*, u*),
`transition_KK_gains.csv` + `.json` (discrete 1 kHz TVLQR gains) and `summary.json` (flight
order and start times).

Sampling (what the controller of `rdip.feedback.controller` does): transition step k = 0..n-1 runs over
[t_k, t_k + dt), t_k = k dt, with x*_k, u*_k from the trajectory CSV row k and K_k from the gains
CSV row k; n = T / dt. At step n the hold phase at the target takes over with x_ref = x_end (the
catalogue's end state from the sidecar, angles unwrapped: transition 3 ends at alpha = 2 pi), u_ref = 0 and the
target's hold gain. The law is `u = u* - K (x - x*)` with the alpha and beta errors wrapped into
[-pi, pi); the integral state x7 restarts at 0 at every phase change.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip import __version__
from rdip.core.equilibria import Equilibrium, equilibria, equilibrium_by_name
from rdip.core.errors import RdipError
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import STATE_NAMES, STATE_UNITS
from rdip.core.params import Params
from rdip.feedback.hold import Q_HOLD, R_HOLD, design_hold
from rdip.feedforward.files import TrajectoryFileError, read_numeric_csv, read_trajectory

SIGN_CONVENTION = "u = u* - K (x - x*)"
EXPORT_FORMAT = "rdip-export"
EXPORT_FORMAT_VERSION = 1
GAINS_HEADER = "t," + ",".join(f"K{i}" for i in range(1, 8))


class RunFolderError(RdipError):
    """A run folder is missing a file, or its files disagree with each other."""


@dataclass(frozen=True)
class TransitionTable:
    """One transition at the control rate. n steps; t: (n,) [s] from 0; x_ref: (n, 7) in
    `STATE_NAMES` order; u_ref: (n,) [rad/s^2]; K: (n, 7).
    x_start, x_end: (7,) the exact boundary states of the catalogue (the CSV's first and last
    rows equal them to the solver's boundary tolerance). `limits`: theta_max [rad],
    theta_dot_max [rad/s], u_max [rad/s^2] (+ optional alpha/beta bounds, None when unset)."""

    number: int
    start: str
    end: str
    start_s: float
    T: float
    t: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    K: np.ndarray
    x_end: np.ndarray
    x_start: np.ndarray
    limits: dict
    cost: float

    @property
    def n_steps(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class HoldTable:
    """LQ hold at one equilibrium: K_d (7,) discrete 1 kHz gain (what the controller runs), K_c
    (7,) the continuous LQR gain; x_ep (7,) the equilibrium with wrapped angles."""

    name: str
    label: str
    x_ep: np.ndarray
    K_d: np.ndarray
    K_c: np.ndarray


@dataclass(frozen=True)
class PhaseEntry:
    """One phase of the tour. kind 'hold' or 'transition'; `transition` 0 for holds; `ep` the
    held equilibrium (hold) or the target (transition); x_ref (7,) the hold reference (unwrapped
    angles; for a transition: its first state); start_s, duration_s [s]."""

    kind: str
    transition: int
    ep: str
    start_s: float
    duration_s: float
    n_steps: int
    x_ref: np.ndarray
    u_max: float
    theta_max: float


@dataclass(frozen=True)
class RunTables:
    """Everything of a run folder that a deployed controller needs, in flight order."""

    run_dir: Path
    params: Params
    params_hash: str
    run_rdip_version: str
    dt: float
    transitions: tuple[TransitionTable, ...]
    holds: tuple[HoldTable, ...]
    phases: tuple[PhaseEntry, ...]
    tracking_Q: np.ndarray
    tracking_R: np.ndarray

    @property
    def order(self) -> list[int]:
        return [tr.number for tr in self.transitions]

    def transition(self, number: int) -> TransitionTable:
        for tr in self.transitions:
            if tr.number == number:
                return tr
        raise RunFolderError(f"{self.run_dir}: no transition {number}")

    def hold(self, name: str) -> HoldTable:
        return next(h for h in self.holds if h.name == name)

    def manifest(self) -> dict:
        """The non-tabular facts, as JSON-ready data (every format carries them)."""
        return {
            "format": EXPORT_FORMAT,
            "format_version": EXPORT_FORMAT_VERSION,
            "exported_by": f"rdip {__version__}",
            "run_rdip_version": self.run_rdip_version,
            "params_hash": self.params_hash,
            "sign_convention": SIGN_CONVENTION,
            "angle_errors": "alpha and beta errors wrapped into [-pi, pi) before the law",
            "integral_state": "x7 = integral of theta restarts at 0 at every phase change",
            "state_order": list(STATE_NAMES),
            "state_units": list(STATE_UNITS),
            "input": "u = theta_ddot [rad/s^2], saturated at the phase's u_max",
            "dt_s": self.dt,
            "sampling": "transition step k = 0..n-1 applies x*_k, u*_k, K_k over "
            "[k dt, (k+1) dt); after step n-1 the hold at the target takes over "
            "(x_ref = x_end, u_ref = 0, the hold gain of the target)",
            "order": self.order,
            "tracking_Q_diag": np.diag(self.tracking_Q).tolist(),
            "tracking_R": self.tracking_R.ravel().tolist(),
            "hold_Q_diag": np.diag(Q_HOLD).tolist(),
            "hold_R": R_HOLD.ravel().tolist(),
        }


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{path}: missing (is this a folder written by `rdip run`?)") from None
    except json.JSONDecodeError as e:
        raise RunFolderError(f"{path}: not valid JSON ({e})") from None


def _read_gains(path: Path) -> tuple[np.ndarray, np.ndarray]:
    header, data = read_numeric_csv(path, RunFolderError)
    if header != GAINS_HEADER or data.shape[1] != 8:
        raise RunFolderError(f"{path}: header must be '{GAINS_HEADER}'")
    if not np.all(np.isfinite(data)):
        raise RunFolderError(f"{path}: contains NaN or inf")
    return data[:, 0], data[:, 1:]


def load_run_folder(run_dir: Path) -> RunTables:
    """Read and cross-check a run folder; raises RunFolderError (an RdipError) on any gap."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFolderError(f"{run_dir}: no such run folder")
    if not (run_dir / "params.toml").exists():
        raise RunFolderError(f"{run_dir / 'params.toml'}: missing (not a run folder?)")
    params = Params.from_toml(run_dir / "params.toml")
    summary = _read_json(run_dir / "summary.json")
    phash = params.content_hash()
    if summary.get("params_hash") not in (None, phash):
        raise RunFolderError(
            f"{run_dir}: summary.json was written for parameters {summary['params_hash']} but "
            f"params.toml has {phash}"
        )
    entries = summary.get("transitions") or []
    if not entries:
        raise RunFolderError(f"{run_dir / 'summary.json'}: lists no transitions")
    transitions = []
    tracking_Q = tracking_R = None
    for m in entries:
        number = int(m["number"])
        csv_path = run_dir / f"transition_{number:02d}.csv"
        try:
            stored = read_trajectory(csv_path, params)
        except TrajectoryFileError as e:
            raise RunFolderError(str(e)) from None
        gpath = run_dir / f"transition_{number:02d}_gains.csv"
        tk, K = _read_gains(gpath)
        gmeta = _read_json(gpath.with_suffix(".json"))
        if gmeta.get("sign_convention") != SIGN_CONVENTION:
            raise RunFolderError(
                f"{gpath.with_suffix('.json')}: sign convention {gmeta.get('sign_convention')!r}, "
                f"expected {SIGN_CONVENTION!r}"
            )
        dt = float(gmeta.get("dt_s", SAMPLE_PERIOD))
        s = stored.sampled
        n = K.shape[0]
        if s.t.size != n + 1 or np.max(np.abs(s.t[:n] - tk)) > 1e-9:
            raise RunFolderError(
                f"{gpath}: {n} gain rows do not match the {s.t.size} samples of "
                f"{csv_path.name} (expected one gain row per control step, T / dt = n)"
            )
        if np.max(np.abs(np.diff(tk) - dt)) > 1e-9:
            raise RunFolderError(f"{gpath}: times are not spaced by dt = {dt} s")
        tr = stored.meta["transition"]
        transitions.append(
            TransitionTable(
                number=number,
                start=tr["start"],
                end=tr["end"],
                start_s=float(m["start_s"]),
                T=float(tr["T"]),
                t=tk,
                x_ref=s.x[:n].copy(),
                u_ref=s.u[:n].copy(),
                K=K,
                x_end=np.array(tr["xT"], dtype=float),
                x_start=np.array(tr["x0"], dtype=float),
                limits=dict(tr["limits"]),
                cost=stored.cost,
            )
        )
        tracking_Q = np.diag(gmeta.get("Q", [np.nan] * 7))
        tracking_R = np.atleast_2d(gmeta.get("R", [np.nan]))
    holds = tuple(_hold_table(ep, params, dt) for ep in equilibria(2))
    phases = _phases(transitions, dt)
    return RunTables(
        run_dir,
        params,
        phash,
        str(summary.get("rdip_version", "unknown")),
        dt,
        tuple(transitions),
        holds,
        phases,
        tracking_Q,
        tracking_R,
    )


def _hold_table(ep: Equilibrium, params: Params, dt: float) -> HoldTable:
    d = design_hold(ep, params, dt=dt)
    return HoldTable(ep.name, ep.label, ep.state.copy(), d.K_d[0].copy(), d.K_c[0].copy())


def _phases(trs: list[TransitionTable], dt: float) -> tuple[PhaseEntry, ...]:
    """hold, transition, hold, ... as `rdip.feedback.schedule.build_schedule` lays them out: the first
    hold at the first transition's start state, each later hold at the previous end state, the
    tour ending one cycle after the last transition started."""
    starts = [tr.start_s for tr in trs]
    cycle = starts[1] - starts[0] if len(starts) > 1 else starts[0]
    end_s = starts[-1] + cycle
    phases = []
    t = 0.0
    first = trs[0]
    x_hold = first.x_start.copy()
    ep = first.start
    u_max = first.limits["u_max"]
    for tr in trs:
        phases.append(_hold(ep, t, tr.start_s, x_hold, u_max, tr.limits["theta_max"], dt))
        phases.append(
            PhaseEntry(
                "transition",
                tr.number,
                tr.end,
                tr.start_s,
                tr.n_steps * dt,
                tr.n_steps,
                tr.x_ref[0].copy(),
                float(tr.limits["u_max"]),
                float(tr.limits["theta_max"]),
            )
        )
        t = round(tr.start_s + tr.n_steps * dt, 9)
        ep, x_hold, u_max = tr.end, tr.x_end.copy(), tr.limits["u_max"]
    phases.append(_hold(ep, t, end_s, x_hold, u_max, trs[-1].limits["theta_max"], dt))
    return tuple(phases)


def _hold(ep: str, a: float, b: float, x: np.ndarray, u_max, theta_max, dt) -> PhaseEntry:
    equilibrium_by_name(ep)  # raises on a name that is no equilibrium
    n = int(round((b - a) / dt))
    return PhaseEntry("hold", 0, ep, a, n * dt, n, x, float(u_max), float(theta_max))
