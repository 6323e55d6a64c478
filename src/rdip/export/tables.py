"""Read a finished run folder (written by `rdip run --out DIR`) into the tables a real-time
controller runs; every export format writes these same tables.

Sources, read through rdip.experiment.records (which owns the layout): the controller's
parameters, each transition's feedforward x*, u* and discrete 1 kHz TVLQR gains, the hold LQR
gains the run designed and ran (a folder of an older rdip without them is refused: re-run), and
the summary (flight order and start times). Every file is checked against the run folder's
checksum manifest and for consistency before it is used (the `RunRecord` of
rdip.experiment.records.run): a swapped sidecar, an edited trajectory row or gain row is
refused with the file named.

Sampling (what the controller of `rdip.feedback.controller` does): transition step k = 0..n-1 runs over
[t_k, t_k + dt), t_k = k dt, with x*_k, u*_k from the trajectory CSV row k and K_k from the gains
CSV row k; n = T / dt. At step n the hold phase at the target takes over with x_ref = x_end (the
catalogue's end state from the sidecar, angles unwrapped: transition 3 ends at alpha = 2 pi), u_ref = 0 and the
target's hold gain. The law is `u = u* - K (x - x*)` with the alpha and beta errors wrapped into
[-pi, pi); the integral state x7 restarts at 0 at every phase change.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rdip._version import __version__
from rdip.core.equilibria import equilibrium_by_name
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import STATE_NAMES, STATE_UNITS
from rdip.core.params import Params
from rdip.design.apply import schedule_options
from rdip.design.file import design_of_summary
from rdip.experiment.records import gains as rg
from rdip.experiment.records import layout as rf
from rdip.experiment.records.gains import GAINS_HEADER, SIGN_CONVENTION
from rdip.experiment.records.layout import RunFolderError
from rdip.experiment.records.run import open_run

__all__ = ["GAINS_HEADER", "SIGN_CONVENTION", "RunFolderError", "RunTables", "load_run_folder"]

EXPORT_FORMAT = "rdip-export"
EXPORT_FORMAT_VERSION = 1


@dataclass(frozen=True)
class TransitionTable:
    """One transition at the control rate. n steps; t: (n,) [s] from 0; x_ref: (n, 7) in
    `STATE_NAMES` order; u_ref: (n,) [rad/s^2]; K: (n, 7).
    x_start, x_end: (7,) the exact boundary states of the catalogue (the CSV's first and last
    rows equal them to the solver's boundary tolerance). `limits`: theta_max [rad],
    theta_dot_max [rad/s] (the catalogue's), u_max [rad/s^2]: the controller's |u| clip the run
    flew (the catalogue's u limit scaled and capped by the run's design:
    `rdip.feedback.schedule.ScheduleOptions.u_limit`; the feedforward keeps the catalogue's own)
    (+ optional alpha/beta bounds, None when unset);
    `energy` the feedforward's integral of u^2 dt [rad^2/s^3]."""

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
    energy: float

    @property
    def n_steps(self) -> int:
        return int(self.t.size)


@dataclass(frozen=True)
class HoldTable:
    """LQ hold at one equilibrium as the run stored it: K_d (7,) discrete 1 kHz gain (what the
    controller runs), K_c (7,) the continuous LQR gain; x_ep (7,) the equilibrium with wrapped
    angles; Q (7, 7), R (1, 1) the weights."""

    name: str
    label: str
    x_ep: np.ndarray
    K_d: np.ndarray
    K_c: np.ndarray
    Q: np.ndarray
    R: np.ndarray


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
            "hold_Q_diag": np.diag(self.holds[0].Q).tolist(),
            "hold_R": self.holds[0].R.ravel().tolist(),
        }


def load_run_folder(run_dir: Path, warn: Callable[[str], None] | None = None) -> RunTables:
    """Read and cross-check a run folder; raises RunFolderError (an RdipError) on any gap.
    Every file is checked against the folder's checksum manifest before it is read (a folder
    of an older rdip without one: a warning line on `warn`, default stderr) and for
    consistency (rdip.experiment.records); the flight order must chain (each transition
    starts at the equilibrium the previous one ended at, the last returns to the first) with
    the summary's start times after each other."""
    run = open_run(Path(run_dir), warn)
    params = run.params
    design = design_of_summary(run.summary, str(run.path / rf.SUMMARY))
    options = schedule_options(design)
    transitions = []
    tracking_Q = tracking_R = None
    dt = SAMPLE_PERIOD
    for m in run.summary["transitions"]:
        number = int(m["number"])
        stored = run.trajectory(number)
        gains = run.gains(number, stored)
        tk, K = gains.t, gains.K
        dt = float(gains.meta.get("dt_s", SAMPLE_PERIOD))
        s = stored.sampled
        n = K.shape[0]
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
                limits=dict(tr["limits"])
                | {"u_max": options.u_limit(float(tr["limits"]["u_max"]))},
                energy=stored.energy,
            )
        )
        tracking_Q = np.diag(gains.meta.get("Q", [np.nan] * 7))
        tracking_R = np.atleast_2d(gains.meta.get("R", [np.nan]))
    _check_chain(transitions, run.path, run.tour_duration_s)
    holds = tuple(_hold_table(h, dt, run.path) for h in run.holds())
    phases = _phases(transitions, run.tour_duration_s, dt)
    return RunTables(
        run.path,
        params,
        params.content_hash(),
        run.rdip_version,
        dt,
        tuple(transitions),
        holds,
        phases,
        tracking_Q,
        tracking_R,
    )


def _check_chain(trs: list[TransitionTable], run_dir: Path, end_s: float) -> None:
    """The flown order chains (as `rdip.feedforward.catalogue.Catalogue.chain_problems` asks of
    a tour), no transition starts before the previous one ended, and the tour (`end_s`) ends
    after the last one."""
    last = trs[-1]
    if not end_s >= last.start_s + last.T - 1e-9:
        raise RunFolderError(
            f"{run_dir / rf.SUMMARY}: the tour ends at {end_s:g} s, before transition "
            f"{last.number} ends"
        )
    for prev, nxt in zip(trs, trs[1:] + trs[:1], strict=True):
        if equilibrium_by_name(nxt.start).index != equilibrium_by_name(prev.end).index:
            raise RunFolderError(
                f"{run_dir / rf.trajectory_sidecar_name(nxt.number)}: transition {nxt.number} "
                f"starts at {nxt.start}, but transition {prev.number} before it ends at "
                f"{prev.end}"
            )
    for prev, nxt in itertools.pairwise(trs):
        if nxt.start_s < prev.start_s + prev.T - 1e-9:
            raise RunFolderError(
                f"{run_dir / rf.SUMMARY}: transition {nxt.number} starts at {nxt.start_s:g} s, "
                f"before transition {prev.number} ends"
            )


def _hold_table(h: rg.StoredHold, dt: float, run_dir: Path) -> HoldTable:
    if abs(h.dt - dt) > 1e-12:
        raise RunFolderError(
            f"{run_dir / rf.HOLDS}: {h.name} designed for dt = {h.dt} s, the gains run at {dt} s"
        )
    return HoldTable(h.name, h.label, h.x_ep.copy(), h.K_d.copy(), h.K_c.copy(), h.Q, h.R)


def _phases(trs: list[TransitionTable], end_s: float, dt: float) -> tuple[PhaseEntry, ...]:
    """hold, transition, hold, ... as `rdip.feedback.schedule.build_schedule` lays them out: the
    first hold at the first transition's start state, each later hold at the previous end state,
    the last one until the tour's end `end_s` [s]."""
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
