"""The C controller's tables beyond the law: the Kalman filter's prediction and update tables
(Ad, Bd, L) of every phase, the phases themselves and the controller's settings.

Nothing here is re-derived. The tables come from `rdip.feedback.schedule.build_schedule`, the
code that builds the Python controller's schedule, run on what the run folder stored: the
trajectories' collocation knots, the controller's parameters and the profile's measurement
model (summary.json: quantised encoders, noise) and the design it flew (summary.json's
design: weights, estimator noise, adaptive tracking; the phases' limits as flown). The rebuilt
schedule is checked against the folder's own tables (RunTables) before use: the same phases,
the stored TVLQR gains and hold gains to 1e-9 relative (the same recursion on the same knots
gives them bit for bit; a folder whose gains were edited or designed otherwise is refused) and
the stored references to 1e-9. A design with adaptive tracking (rdip.feedback.adaptive) gets
its tables rebuilt the same way (the run folder stores none) and checked against the design:
every transition and no hold has them, with the design's n_dir directions, bounded as its
`parameter_bound` says, G (n, 7, n_dir), K_c (n, n_dir),
L_c (n, n_dir, 3) finite; `g_rows` records the state rows of G that are not zero at some step
(the export stores only those).
The controller's settings (delay, margins, brake) are those `rdip run` flies with: the
profile's delay and `TransitionController`'s defaults, read from a controller built on the
rebuilt schedule.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rdip.design.apply import holds_for, schedule_options, tracking_for
from rdip.design.file import design_of_summary
from rdip.experiment.records.layout import SUMMARY, RunFolderError
from rdip.experiment.records.run import open_run
from rdip.export.tables import RunTables
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Phase, Schedule, build_schedule
from rdip.feedforward.catalogue import Catalogue

GAIN_RTOL = 1e-9  # rebuilt vs stored gains, relative to the largest |K| of the phase
REF_ATOL = 1e-9  # rebuilt vs stored references [rad, rad/s]


@dataclass(frozen=True)
class ControllerSettings:
    """What `rdip run`'s TransitionController flew with: `delay_steps` (0 or 1),
    `theta_margin` [rad], `neighbourhood` [rad], `encoder_gate` [counts] (None: no encoder
    checks), `brake_tau` [s], `rest_rate` [rad/s]."""

    delay_steps: int
    theta_margin: float
    neighbourhood: float
    encoder_gate: float | None
    brake_tau: float
    rest_rate: float


@dataclass(frozen=True)
class EstimatorTables:
    """`schedule`: the Python controller's schedule, rebuilt (every Phase with its x_ref, u_ref,
    K, Ad (rows, 7, 7), Bd (rows, 7), L (rows, 6, 3); rows = n for a transition, 1 for a
    hold; a transition's `adaptive`: its AdaptiveTables or None); `holds[ep index]`: (Ad (7, 7),
    Bd (7,), L (6, 3)) of the hold at that equilibrium (every hold phase at it runs these);
    `quantised`, `noise_std` [rad]: the measurement model the Kalman gains assume; `g_rows`:
    the state rows where some adaptive transition's G is not zero (ascending; () without
    adaptive tracking: G is zero in every other row at every step)."""

    schedule: Schedule
    settings: ControllerSettings
    holds: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]
    quantised: bool
    noise_std: float
    g_rows: tuple[int, ...] = ()

    @property
    def n_dir(self) -> int:
        """The most parameter directions a transition estimates (0: no adaptive tracking)."""
        return max((p.adaptive.n_dir for p in self.schedule.phases if p.adaptive), default=0)

    @property
    def transition_steps(self) -> int:
        return sum(p.n for p in self.schedule.phases if p.kind == "transition")


def load_estimator(tables: RunTables) -> EstimatorTables:
    """Rebuild the run's schedule (module docstring) and check it against `tables`; raises
    RunFolderError naming the file on any disagreement."""
    run = open_run(tables.run_dir)
    profile = run.summary.get("profile")
    if not isinstance(profile, dict) or not {"quantise", "delay_steps"} <= profile.keys():
        raise RunFolderError(
            f"{run.path / SUMMARY}: records no plant profile (quantise, delay_steps): the "
            "estimator's tables cannot be rebuilt; re-run with this rdip"
        )
    stored = {n: run.trajectory(n) for n in run.order}
    trs = []
    for n in run.order:
        if stored[n].transition is None:
            raise RunFolderError(f"{run.path}: transition {n}'s sidecar records no transition")
        trs.append(stored[n].transition)
    starts = [float(m["start_s"]) for m in run.summary["transitions"]]
    cycle = starts[1] - starts[0] if len(starts) > 1 else run.tour_duration_s - starts[0]
    quantised, noise = bool(profile["quantise"]), float(profile.get("noise_std", 0.0))
    design = design_of_summary(run.summary, str(run.path / SUMMARY))
    # The limits the controller flew (the phase tables), not the ones the feedforward was
    # solved within (the sidecars; tighter by the design's margins).
    flown = {e.transition: (e.theta_max, e.u_max) for e in tables.phases if e.transition}
    trs = [
        tr.with_(
            limits=replace(tr.limits, theta_max=flown[tr.number][0], u_max=flown[tr.number][1])
        )
        if tr.number in flown
        else tr
        for tr in trs
    ]
    catalogue = Catalogue("run", tuple(trs), str(run.path))
    trajectories = {n: s.knots for n, s in stored.items()}
    holds = holds_for(design, run.params, tables.dt)
    # The catalogue above carries the limits flown (the clip the design's command and drive
    # limits made of the catalogue's), so those two options must not apply a second time.
    options = replace(schedule_options(design), command_limit=1.0, drive_limit=0.0)
    schedule = build_schedule(
        catalogue,
        trajectories,
        run.params,
        tracking=tracking_for(catalogue, trajectories, run.params, design, holds, dt=tables.dt),
        holds=holds,
        options=options,
        quantised=quantised,
        noise_std=noise,
        first_start=starts[0],
        cycle=cycle,
        dt=tables.dt,
    )
    _check(schedule, tables, trajectories, design.controller.drive_lag)
    g_rows = _check_adaptive(schedule, design, run.path / SUMMARY)
    delay = int(profile["delay_steps"])
    c = TransitionController(schedule, delay_steps=delay)  # rdip run's settings
    settings = ControllerSettings(
        delay, c.theta_margin, c.neighbourhood, c.encoder_gate, c.brake_tau, c.rest_rate
    )
    holds = {}
    for p in schedule.phases:
        if p.kind == "hold":
            tabs = (p.Ad[0], p.Bd[0], p.L[0])
            ep = p.equilibrium.index
            if ep in holds and any(
                not np.array_equal(a, b) for a, b in zip(holds[ep], tabs, strict=True)
            ):
                raise RunFolderError(f"{run.path}: two holds at {p.equilibrium.name} differ")
            holds[ep] = tabs
    return EstimatorTables(schedule, settings, holds, quantised, noise, g_rows)


def _check_adaptive(schedule: Schedule, design, where) -> tuple[int, ...]:
    """The rebuilt adaptive tables against `design` (module docstring); the rows of G that are
    not zero at some step."""
    est = design.estimator
    nd = est.parameter_directions if est.adaptive else 0
    nonzero = np.zeros(7, dtype=bool)
    for ph in schedule.phases:
        ad = ph.adaptive
        if ph.kind == "hold" or nd == 0:
            if ad is not None:
                raise RunFolderError(
                    f"{where}: {ph.label} has adaptive tables design '{design.name}' has not"
                )
            continue
        if ad is None or ad.n_dir != nd:
            got = "none" if ad is None else f"{ad.n_dir} directions"
            raise RunFolderError(
                f"{where}: {ph.label}: adaptive tables rebuilt with {got}, design "
                f"'{design.name}' estimates {nd}"
            )
        if ad.bound != est.parameter_bound:
            raise RunFolderError(
                f"{where}: {ph.label}: the estimate is "
                f"{f'bounded at {ad.bound:g}' if ad.bound > 0 else 'not bounded'}, design "
                f"'{design.name}' has parameter_bound = {est.parameter_bound:g}"
            )
        n = ph.K.shape[0]
        for name, shape in (("G", (n, 7, nd)), ("K_c", (n, nd)), ("L_c", (n, nd, 3))):
            a = getattr(ad, name)
            if a.shape != shape or not np.isfinite(a).all():
                raise RunFolderError(
                    f"{where}: {ph.label}: adaptive table {name} rebuilt as {a.shape}, not a "
                    f"finite {shape}"
                )
        nonzero |= np.any(ad.G != 0, axis=(0, 2))
    return tuple(int(i) for i in np.flatnonzero(nonzero))


def _check(schedule: Schedule, tables: RunTables, trajectories: dict, drive_lag: float) -> None:
    """The rebuilt phases against the run's tables. With the design's `drive_lag` [s] the
    controller's u_ref is the feedforward's lead u* + drive_lag du*/dt (rdip.feedback.schedule):
    then the run's u* is checked against the stored trajectory's, which the lead is made of."""
    where = tables.run_dir
    if len(schedule.phases) != len(tables.phases):
        raise RunFolderError(
            f"{where}: the rebuilt schedule has {len(schedule.phases)} phases, the run's "
            f"{len(tables.phases)}"
        )
    for ph, entry in zip(schedule.phases, tables.phases, strict=True):
        start = int(round(entry.start_s / tables.dt))
        same = (
            ph.kind == entry.kind
            and (ph.transition or 0) == entry.transition
            and ph.start == start
            and ph.n == entry.n_steps
            and ph.equilibrium.name == entry.ep
            and ph.u_max == entry.u_max
            and ph.theta_max == entry.theta_max
        )
        if not same:
            raise RunFolderError(f"{where}: the rebuilt schedule's {ph.label} is not the run's")
        if ph.kind == "hold":
            K, x_ref, u_ref = tables.hold(entry.ep).K_d[None], entry.x_ref[None], np.zeros(1)
        else:
            tr = tables.transition(entry.transition)
            K, x_ref, u_ref = tr.K, tr.x_ref, tr.u_ref
        _close(ph, "K", ph.K, K, GAIN_RTOL * np.abs(K).max(), where)
        rows = x_ref.shape[0]
        _close(ph, "x_ref", ph.x_ref[:rows], x_ref, REF_ATOL, where)
        if ph.kind == "transition" and drive_lag:
            u_star = trajectories[ph.transition].input(tables.transition(ph.transition).t)
            _close(ph, "u_ref", u_star, u_ref, REF_ATOL, where)
        else:
            _close(ph, "u_ref", ph.u_ref[:rows], u_ref, REF_ATOL, where)


def _close(ph: Phase, what: str, got: np.ndarray, want: np.ndarray, tol: float, where) -> None:
    if got.shape != want.shape or not np.abs(got - want).max() <= tol:
        off = np.abs(got - want).max() if got.shape == want.shape else f"shape {got.shape}"
        raise RunFolderError(
            f"{where}: {ph.label}: {what} rebuilt from the stored trajectories is not the run's "
            f"(off by {off}; tolerance {tol:.3g}): the gains were not designed from these files"
        )
