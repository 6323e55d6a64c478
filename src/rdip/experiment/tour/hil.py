"""`rdip hil`: the tour of `rdip run` flown over a link to a rig (hardware, or `rdip
virtual-rig`), clocked by the rig's samples, recorded in the same run folder plus the link's
timing (rdip.link.timing).

What differs from a simulated run: the rig's true state is unknown, so the log's x_true columns
hold the measured angles and the estimated rates (the success rule is judged on the encoder
readings); u_actual is the command the rig reports it applied; plant_params.toml repeats the
controller's model (the rig's parameters are unknown); the profile is 'hil' (quantised
encoders at the rig's CPR, the link's one-sample delay).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from rdip.experiment.flight.loop import transition_metrics
from rdip.experiment.tour.plan import TourPlan, plan_tour
from rdip.experiment.tour.run import (
    RunResult,
    flight_progress,
    summary_dict,
    summary_text,
    write_run,
)
from rdip.feedback.controller import TransitionController
from rdip.feedforward.catalogue import Catalogue
from rdip.feedforward.pipeline import SolverSettings
from rdip.link import messages as m
from rdip.link.handshake import handshake, host_hello
from rdip.link.host import Flight, HostTimeouts, fly
from rdip.link.realtime import realtime, settle_heap
from rdip.link.transport import open_host_link
from rdip.rig.plant import PlantProfile

HIL_PROFILE = PlantProfile("hil", quantise=True, delay_steps=1)


@dataclass(frozen=True)
class HilRun:
    """A flown (or stopped) HIL run: the run record and the link's side of it."""

    result: RunResult
    flight: Flight
    address: str
    rig: m.RigInfo
    timeouts: HostTimeouts
    host_conditions: str = ""  # the host's scheduler and collector during the flight

    def link_doc(self) -> dict:
        """link_timing.json: the address, the rig's handshake, the timeouts, the counters and
        latency figures, and how the run ended."""
        r = self.rig
        return {
            "address": self.address,
            "rig": {
                "protocol_version": r.version,
                "period_us": r.period_us,
                "cpr": list(r.cpr),
                "theta_limit_rad": r.theta_limit,
                "u_max": r.u_max,
                "watchdog_ms": r.watchdog_ms,
                "lockstep": r.lockstep,
                "simulated": bool(r.flags & m.FLAG_SIMULATED),
            },
            "timeouts_s": {
                "late": self.timeouts.late_s,
                "lost": self.timeouts.lost_s,
                "stop": self.timeouts.stop_s,
            },
            "host_conditions": self.host_conditions,
            "stop": self.flight.stop,
            **self.flight.stats.as_dict(r.period_us),
        }


def tour_needs(schedule, theta_margin: float) -> tuple[float, float]:
    """(|theta| [rad], |u| [rad/s^2]) the tour may need of the rig: the largest limit of any
    phase (the command clip the design flies), theta with the supervisor's margin (its brake
    may use it)."""
    th = max(p.theta_max for p in schedule.phases) + theta_margin
    return th, max(p.u_max for p in schedule.phases)


def plan_for_hil(
    params,
    catalogue: Catalogue,
    settings: SolverSettings,
    cache_dir: Path | None,
    workers: int,
    noise_std: float = 0.0,
    progress=print,
    design=None,
) -> TourPlan:
    """The tour's plan as `rdip run` makes it, for a rig with quantised encoders."""
    return plan_tour(
        params,
        catalogue,
        settings,
        cache_dir,
        workers,
        quantised=True,
        noise_std=noise_std,
        progress=progress,
        design=design,
    )


def run_hil(
    address: str,
    plan: TourPlan,
    watchdog_ms: int = 20,
    connect_timeout: float = 10.0,
    timeouts: HostTimeouts | None = None,
    progress=print,
) -> HilRun:
    """Open the link, shake hands, fly the planned tour and return the record."""
    schedule, timings, catalogue = plan.schedule, dict(plan.timings), plan.catalogue
    controller = TransitionController(schedule, delay_steps=1)
    theta_need, u_need = tour_needs(schedule, controller.theta_margin)
    settle_heap()  # before the handshake: the rig's watchdog runs from its acceptance
    with open_host_link(address) as link:
        rig = handshake(link, host_hello(theta_need, u_need, watchdog_ms), connect_timeout)
        timeouts = timeouts or (HostTimeouts.lockstep() if rig.lockstep else HostTimeouts())
        progress(
            f"connected to {link.address}: {'virtual' if rig.flags & m.FLAG_SIMULATED else ''}"
            f" rig, {'lockstep' if rig.lockstep else 'real time'}, CPR {tuple(rig.cpr)}, "
            f"watchdog {rig.watchdog_ms} ms"
        )
        tick = flight_progress(progress, schedule, controller)
        t0 = time.perf_counter()
        with realtime(enabled=not rig.lockstep) as conditions:
            flight = fly(link, schedule, controller, timeouts, tick, lockstep=rig.lockstep)
        timings["experiment_s"] = time.perf_counter() - t0
    flown = len(flight.log.t) * schedule.dt
    timings["real_time_factor"] = flown / max(timings["experiment_s"], 1e-9)
    params = plan.params
    result = RunResult(
        params=params,
        plant_params=params,
        profile=HIL_PROFILE,
        seed=0,
        items=plan.items,
        schedule=schedule,
        tracking=plan.tracking,
        log=flight.log,
        metrics=transition_metrics(flight.log, schedule),
        timings=timings,
        holds=plan.holds,
        showcase=catalogue.showcase().number,
        plant_kind="hil",
        design=plan.design,
        price=plan.price,
    )
    return HilRun(result, flight, address, rig, timeouts, conditions)


def hil_summary(run: HilRun) -> dict:
    """summary.json of a HIL run: `rdip run`'s, with the link's figures under 'link'."""
    doc = summary_dict(run.result)
    doc["seed"] = None  # no simulated mismatch was drawn
    doc["link"] = {
        k: v for k, v in run.link_doc().items() if k not in ("latency_histogram", "interval_us")
    }
    doc["state_source"] = (
        "x_true columns: measured angles, estimated rates (the rig's true state is unknown)"
    )
    return doc


def hil_summary_text(run: HilRun) -> str:
    d = run.link_doc()
    lat = d["latency_us"]
    line = (
        f"link {run.address}: {d['samples']} samples, {d['frames_lost']} lost, "
        f"{d['frames_corrupt']} corrupt, {d['frames_out_of_order']} out of order, "
        f"{d['frames_late']} late; rig missed {d['rig_missed_commands']} commands; host "
        f"latency median {_us(lat['median'])}, 99.9th percentile {_us(lat['p99_9'])}, max "
        f"{_us(lat['max'])}; {d['host_deadline_misses']} host deadline misses"
    )
    stop = run.flight.stop
    if stop is not None:
        line += f"\nstopped at t = {stop['time_s']:.3f} s by the {stop['by']}: {stop['reason']}"
    return summary_text(run.result) + "\n" + line


def _us(v) -> str:
    return "-" if v is None else f"{v:.0f} us"


def write_hil(out: Path, run: HilRun, force: bool = False, cache_dir: Path | None = None) -> None:
    """The run folder of `rdip run` (rdip.experiment.records) plus link_timing.json and its
    figure, complete or absent."""
    import json

    from rdip.core.fileio import atomic_write_text
    from rdip.experiment.records import layout as rf
    from rdip.link.timing import figure_latency
    from rdip.viz.feedforward import save_figure

    res = run.result
    title = (
        f"{res.tour_duration_s:g} s tour over the link {run.address}: "
        f"{res.n_succeeded}/{len(res.metrics)} succeeded"
    )
    period = run.rig.period_us

    def extra(stage: Path) -> None:
        atomic_write_text(stage / rf.LINK_TIMING, json.dumps(run.link_doc(), indent=1) + "\n")
        fig = figure_latency(run.flight.stats, period, f"link {run.address}")
        save_figure(fig, stage / rf.FIGURE_LINK)

    write_run(
        out,
        res,
        force,
        cache_dir,
        summary=hil_summary(run),
        text=hil_summary_text(run),
        title=title,
        extra=extra,
    )
