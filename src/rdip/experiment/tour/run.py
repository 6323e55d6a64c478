"""`rdip run`: the tour of a catalogue flown on a simulated rig (`run_tour`: its plan,
rdip.experiment.tour.plan, then the flight), its summary (`summary_dict`, `summary_text`) and
its run folder with figures and report (`write_run`; the folder's format:
rdip.experiment.records.run).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rdip._version import __version__
from rdip.core.params import Params
from rdip.design.file import Design
from rdip.design.price import price_text
from rdip.experiment.flight.compiled import build_loop, choose_loop
from rdip.experiment.flight.fly import fly
from rdip.experiment.flight.loop import SUCCESS_TOL, ExperimentLog, transition_metrics
from rdip.experiment.tour.plan import TourPlan, plan_tour
from rdip.feedback.controller import TransitionController
from rdip.feedback.hold import HoldGains
from rdip.feedback.schedule import Schedule
from rdip.feedback.tracking import TrackingGains
from rdip.feedforward.batch import BatchItem
from rdip.feedforward.catalogue import Catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import PlantProfile, perturbed_params


@dataclass(frozen=True)
class RunResult:
    """Everything of one run in memory. `holds[name]`: the hold gains at every equilibrium
    (the schedule's holds run these gains); `tracking[number]`: each transition's tracking
    gains; `showcase`: the transition the single-transition figures show
    (`Catalogue.showcase`)."""

    params: Params
    plant_params: Params
    profile: PlantProfile
    seed: int
    items: list[BatchItem]
    schedule: Schedule
    tracking: dict[int, TrackingGains]
    log: ExperimentLog
    metrics: list[dict]
    timings: dict
    holds: dict[str, HoldGains]
    showcase: int
    plant_kind: str = "builtin"
    design: Design = field(default_factory=Design)
    price: list[dict] | None = None  # the feedforward's energy price (TourPlan.price)

    @property
    def tour_duration_s(self) -> float:
        return self.schedule.duration

    @property
    def n_succeeded(self) -> int:
        return sum(bool(m["success"]) for m in self.metrics)

    @property
    def success(self) -> bool:
        return all(m["success"] for m in self.metrics) and self.log.fault_reason is None

    def summary(self) -> str:
        """The table `rdip run` prints (per transition, then the gains)."""
        return summary_text(self)

    def write(self, out: Path, force: bool = False) -> None:
        """The run folder (complete or absent; docs/reference/files.md), with its figures and
        report.html; `force`: replace a folder rdip did not write (rdip.core.guards)."""
        write_run(Path(out), self, force)


def flight_progress(progress, schedule: Schedule, controller: TransitionController):
    """A loop's `progress(k, n)`: a line every 5 simulated seconds with the controller's mode."""

    def tick(k, n):
        if k % 5000 == 0:
            progress(
                f"  t = {k * schedule.dt:4.0f} s of {n * schedule.dt:.0f} s "
                f"({controller.mode}: {controller.phase_label})"
            )

    return tick


def run_tour(
    params: Params,
    catalogue: Catalogue,
    profile: PlantProfile,
    seed: int,
    settings: SolverSettings,
    cache_dir: Path | None,
    workers: int,
    continuous_gains: bool = True,
    progress=print,
    plant_kind: str = "builtin",
    loop: str = "auto",
    design: Design | None = None,
) -> RunResult:
    """Everything of one run, in memory: the tour planned for a rig of `profile`'s sensors
    (rdip.experiment.tour.plan.plan_tour), then flown (`fly_tour`)."""
    plan = plan_tour(
        params,
        catalogue,
        settings,
        cache_dir,
        workers,
        quantised=profile.quantise,
        noise_std=profile.noise_std,
        continuous_gains=continuous_gains,
        progress=progress,
        design=design,
    )
    return fly_tour(plan, profile, seed, plant_kind, loop, progress)


def fly_tour(
    plan: TourPlan,
    profile: PlantProfile,
    seed: int,
    plant_kind: str = "builtin",
    loop: str = "auto",
    progress=print,
) -> RunResult:
    """The planned tour flown once on a simulated rig: `profile`'s imperfections, its parameter
    mismatch drawn from `seed`. `plant_kind`: 'builtin' (the package's model) or 'mujoco'
    (MuJoCo integrates the rig, rdip.rig.mujoco). `loop`: 'python' (the reference,
    rdip.experiment.flight.loop), 'compiled' (rdip.experiment.flight.compiled: the same log,
    one native call; built-in plant only) or 'auto' (compiled where it can be, else python)."""
    schedule, timings = plan.schedule, dict(plan.timings)
    rng = np.random.default_rng(seed)
    plant_params = perturbed_params(plan.params, profile.mismatch, rng)
    controller = TransitionController(schedule, delay_steps=profile.delay_steps)
    loop = choose_loop(loop, plant_kind, schedule)
    t3 = time.perf_counter()
    if loop == "compiled":
        build_loop(profile)  # a first run compiles it: not part of the flight's time
        timings["loop_build_s"] = time.perf_counter() - t3
        t3 = time.perf_counter()
    tick = flight_progress(progress, schedule, controller)
    x0 = plan.catalogue.transitions[0].x0
    log = fly(schedule, plant_params, profile, x0, rng, controller, plant_kind, loop, tick)
    timings["experiment_s"] = time.perf_counter() - t3
    timings["loop"] = loop
    timings["real_time_factor"] = schedule.duration / timings["experiment_s"]
    return RunResult(
        params=plan.params,
        plant_params=plant_params,
        profile=profile,
        seed=seed,
        items=plan.items,
        schedule=schedule,
        tracking=plan.tracking,
        log=log,
        metrics=transition_metrics(log, schedule),
        timings=timings,
        holds=plan.holds,
        showcase=plan.catalogue.showcase().number,
        plant_kind=plant_kind,
        design=plan.design,
        price=plan.price,
    )


def gain_report(res: RunResult) -> list[dict]:
    """Per transition: where the gains spike, and how far the discrete gains the controller
    runs are from the continuous DRE gains (relative to the transition's largest |K_c|)."""
    rows = []
    for number, d in sorted(res.tracking.items()):
        row = {"number": number, **d.spikes()}
        if d.K_c is not None:
            # Relative to the transition's largest gain: near-zero gains make pointwise
            # ratios meaningless.
            rel = np.abs(d.K_c[:-1] - d.K_d).max(axis=1) / np.abs(d.K_c).max()
            row.update(
                {
                    "discrete_vs_continuous_median_rel": float(np.median(rel)),
                    "discrete_vs_continuous_max_rel": float(rel.max()),
                }
            )
        rows.append(row)
    return rows


def summary_dict(res: RunResult) -> dict:
    return {
        "gains": gain_report(res),
        "success": res.success,
        "profile": res.profile.as_dict(),
        "plant": res.plant_kind,
        "seed": res.seed,
        "fault": res.log.fault,  # the safe stop (rdip.experiment.flight.loop.fault_record) or None
        "params_hash": res.params.content_hash(),
        "plant_params_hash": res.plant_params.content_hash(),
        "design": res.design.as_dict(),
        "design_hash": res.design.content_hash(),
        "feedforward_price": res.price,
        "rdip_version": __version__,
        "success_rule": f"over the last second of each {res.schedule.cycle:g} s cycle "
        f"|alpha - alpha_target| and |beta - beta_target| (mod 2 pi) < {SUCCESS_TOL:g} rad, "
        "and no fault",
        "timings": res.timings,
        "transitions": res.metrics,
        "showcase_transition": res.showcase,
        "tour_duration_s": res.tour_duration_s,
    }


def _safe_stop_text(f: dict) -> str:
    """The safe stop in one clause: when found, when the arm was at rest, its peak |theta|."""
    rest = (
        f"at rest at t = {f['at_rest_s']:.3f} s"
        if f["at_rest_s"] is not None
        else "not at rest when the run ended"
    )
    return (
        f" (found at t = {f['time_s']:.3f} s; arm braked, {rest}; peak |theta| after the "
        f"fault {f['peak_abs_theta_after_fault_rad']:.3f} rad, limit + margin "
        f"{f['theta_limit_rad']:g} rad)"
    )


def summary_text(res: RunResult) -> str:
    from rdip.core.textable import format_table

    def f(v, spec):  # None: a transition the run never reached
        return "-" if v is None else format(v, spec)

    rows = [
        (
            m["number"],
            "yes" if m["success"] else ("NO" if m.get("flown", True) else "not flown"),
            f(m["max_abs_alpha_error_rad"], ".3f"),
            f(m["max_abs_beta_error_rad"], ".3f"),
            f(m["last_second_max_error_rad"], ".4f"),
            f(m["peak_abs_theta_rad"], ".3f"),
            f(m["peak_abs_u"], ".1f"),
        )
        for m in res.metrics
    ]
    where = (
        "over a link to the rig"
        if res.plant_kind == "hil"
        else f"plant {res.plant_kind}, profile '{res.profile.name}', seed {res.seed}"
    )
    head = (
        f"{res.tour_duration_s:g} s tour, {where}: "
        f"{res.n_succeeded}/{len(res.metrics)} transitions succeeded"
        + (f"; FAULT: {res.log.fault_reason}" if res.log.fault_reason else "")
        + (_safe_stop_text(res.log.fault) if res.log.fault else "")
        + f"\ndesign '{res.design.name}' ({res.design.content_hash()})"
        + (f"; {price_text(res.price)}" if res.price else "")
    )
    table = format_table(
        (
            "#",
            "success",
            "max|a-a*| [rad]",
            "max|b-b*| [rad]",
            "last-1s err [rad]",
            "peak|theta| [rad]",
            "peak|u| [rad/s^2]",
        ),
        rows,
    )
    grows = [
        (
            g["number"],
            f"{g['max_abs_K_d']:.0f}",
            f"{g['t_max_abs_K_d']:.3f}",
            f"{g['max_eig_P_d']:.3g}",
            f"{100 * g['discrete_vs_continuous_median_rel']:.2f}"
            if "discrete_vs_continuous_median_rel" in g
            else "-",
            f"{100 * g['discrete_vs_continuous_max_rel']:.1f}"
            if "discrete_vs_continuous_max_rel" in g
            else "-",
        )
        for g in gain_report(res)
    ]
    gains = format_table(
        ("#", "max|K_d|", "at t [s]", "max eig P_d", "K_d vs K_c median %", "K_d vs K_c max %"),
        grows,
    )
    table = (
        table + "\n\nTVLQR gains (discrete = what the controller runs; continuous = DRE)\n" + gains
    )
    t = res.timings
    loop = f", {t['loop']} loop" if "loop" in t else ""
    if t.get("loop_build_s", 0.0) >= 0.5:  # compiled by this run, not loaded
        loop += f", built in {t['loop_build_s']:.1f} s"
    tail = (
        f"experiment: {t['experiment_s']:.2f} s for {res.tour_duration_s:g} s simulated "
        f"({t['real_time_factor']:.1f}x real time{loop}); gain design {t['gain_design_s']:.2f} s"
    )
    return f"{head}\n{table}\n{tail}"


def write_run(
    out: Path,
    res: RunResult,
    force: bool = False,
    cache_dir: Path | None = None,
    summary: dict | None = None,
    text: str | None = None,
    title: str | None = None,
    extra=None,
) -> None:
    """Write the whole run folder atomically (complete or absent; its format:
    rdip.experiment.records.run; what it may replace: rdip.core.guards) with its figures 10 and
    11 and report.html. `summary`, `text`, `title` (of Figure 11) default to this module's;
    `extra(stage)` writes further files (a run over a link: rdip.experiment.tour.hil)."""
    from rdip.experiment.records import layout as rf
    from rdip.experiment.records.run import write_run_folder
    from rdip.experiment.report.page import write_folder_report
    from rdip.viz.experiment import figure_experiment, figure_gains
    from rdip.viz.feedforward import save_figure

    if title is None:
        title = (
            f"{res.tour_duration_s:g} s tour on the simulated rig ({res.plant_kind}), profile "
            f"'{res.profile.name}' (seed {res.seed}): {res.n_succeeded}/{len(res.metrics)} "
            "succeeded"
        )
    number = res.showcase if res.showcase in res.tracking else next(iter(res.tracking))

    def finish(stage: Path) -> None:
        save_figure(figure_experiment(res.log, res.schedule, title), stage / rf.FIGURE_TOUR)
        save_figure(figure_gains(res.tracking[number], number), stage / rf.FIGURE_GAINS)
        if extra is not None:
            extra(stage)
        write_folder_report(stage)

    write_run_folder(
        out,
        res,
        summary_dict(res) if summary is None else summary,
        summary_text(res) if text is None else text,
        finish,
        force=force,
        cache_dir=cache_dir,
    )
