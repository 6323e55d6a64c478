"""The robustness benchmark (`rdip robustness`, docs/reference/robustness.md): every transition flown on
its own against one plant imperfection at a time (the axes and their levels:
rdip.experiment.studies.robustness_axes), scored per axis (rdip.experiment.studies.robustness_score).

A flight is one transition alone: a hold of HOLD_BEFORE s at its start, the transition, and the
hold after it until its cycle ends, judged by `rdip.experiment.flight.loop.transition_metrics` as the
tour is. Its schedule (`transition_schedules`) is built from the tour's own gains, so it
flies the tour's gains, estimator tables, references and limits for that transition; only the
hold before it is shorter (the tour's is 5 s minus the previous transition) and its limits are
this transition's (the tour's hold before takes the previous transition's u limit).

Job (`Case`) = (axis, parameter, level, trial, transition); its generator is seeded with
`case_seed` from [seed, axis, parameter, level, trial, transition], so a job's result depends
on --seed and the job alone, whatever the executor, the number of workers, the axes chosen or
--quick (rdip.experiment.studies.executors runs them).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rdip.core.params import Params
from rdip.design.apply import schedule_options
from rdip.experiment.flight.compiled import choose_loop
from rdip.experiment.flight.fly import fly
from rdip.experiment.flight.loop import transition_metrics
from rdip.experiment.studies.executors import Scheduler, parse_scheduler, run_jobs
from rdip.experiment.studies.robustness_axes import (
    AXIS_NAMES,
    SWEPT_PARAMETERS,
    Axis,
    FlightTiming,
    apply,
    get_axis,
    scaled,
)
from rdip.feedback.schedule import Schedule, build_schedule
from rdip.rig.plant import PlantProfile

# The hold before each flown transition [s]: the tour holds 5 s minus the previous transition
# (2.0 s at the least for the paper's catalogue); the estimator has converged after 0.1 s
# (rdip.feedback.supervisor.GATE_WARMUP) and the plant starts at the equilibrium exactly.
HOLD_BEFORE = 2.0


@dataclass(frozen=True)
class Case:
    """One job: transition `transition` at `level` (in the axis's unit) of `axis`, trial
    `trial` (0 on the deterministic axes); `parameter` the scaled field (parameters axis)."""

    axis: str
    parameter: str
    level: float
    trial: int
    transition: int


@dataclass(frozen=True)
class CaseResult:
    """A job's verdict: `success` (the tour's rule), `error` the largest |alpha|, |beta| error
    to the target over the judged last second [rad], `fault` the supervisor's reason or None."""

    case: Case
    success: bool
    error: float
    fault: str | None


@dataclass(frozen=True)
class RobustnessInputs:
    """What every job reads, sent once to each worker: the one-transition schedules by
    transition number (in flight order), the controller's (nominal) parameters, the nominal
    plant profile (robustness_axes.base_profile), the seed, the loop ('auto', 'compiled' or
    'python': rdip.experiment.flight.compiled.choose_loop; the same figures either way)."""

    schedules: dict[int, Schedule]
    params: Params
    profile: PlantProfile
    seed: int
    loop: str = "auto"


def transition_schedules(plan, hold_before: float = HOLD_BEFORE) -> dict[int, Schedule]:
    """{number: the schedule flying that transition alone} from a tour's plan
    (rdip.experiment.tour.plan.TourPlan): its trajectories, tracking and hold gains and the
    options its schedule was built with (rdip.design.apply.schedule_options); the estimator
    assumes quantised encoders and no noise, as the rig profile's schedule."""
    from rdip.feedforward.catalogue import Catalogue

    cat, trajs = plan.catalogue, plan.trajectories
    options = schedule_options(plan.design)
    out = {}
    for tr in cat:
        one = Catalogue(cat.name, (tr,), cat.source)
        out[tr.number] = build_schedule(
            one,
            {tr.number: trajs[tr.number]},
            plan.params,
            tracking={tr.number: plan.tracking[tr.number]},
            holds=plan.holds,
            options=options,
            quantised=True,
            first_start=hold_before,
            cycle=plan.schedule.cycle,
        )
    return out


def flight_timing(schedule: Schedule) -> FlightTiming:
    """Where the one transition of `schedule` lies [s]."""
    (ph,) = [p for p in schedule.phases if p.kind == "transition"]
    start = ph.start * schedule.dt
    return FlightTiming(start, ph.n * schedule.dt, start + schedule.cycle)


def case_seed(seed: int, case: Case) -> list[int]:
    """The job's SeedSequence entropy: --seed, the axis and parameter (indices into the full
    definitions), the level (its float64 bits: any level, the same in every sweep that has
    it), the trial and the transition number."""
    param = SWEPT_PARAMETERS.index(case.parameter) + 1 if case.parameter else 0
    level = int(np.float64(case.level + 0.0).view(np.uint64))  # + 0.0: -0.0 is 0.0
    return [seed, AXIS_NAMES.index(case.axis), param, level, case.trial, case.transition]


def fly_case(s: RobustnessInputs, case: Case, log_only: bool = False):
    """Fly one job: its CaseResult (or, `log_only`, its ExperimentLog)."""
    schedule = s.schedules[case.transition]
    rng = np.random.default_rng(case_seed(s.seed, case))
    axis = get_axis(case.axis)
    plant_params, profile = apply(
        axis, case.level, s.params, s.profile, rng, flight_timing(schedule), case.parameter
    )
    x0 = schedule.phases[0].x_ref[0]  # the first hold's reference: the transition's start
    log = fly(schedule, plant_params, profile, x0, rng, loop=s.loop)  # loop chosen where it runs
    if log_only:
        return log
    (m,) = transition_metrics(log, schedule)
    error = float(m["last_second_max_error_rad"])
    return CaseResult(case, bool(m["success"]), error, log.fault_reason)


def cases(
    axes: Sequence[Axis], transitions: Sequence[int], trials: int, params: Params
) -> tuple[list[Case], dict[str, list[float]]]:
    """(every job of `axes`, {parameter: its levels that are no rigid body, not flown}). The
    deterministic axes fly one trial per level, the random ones `trials`."""
    jobs: list[Case] = []
    unphysical: dict[str, list[float]] = {}
    for axis in axes:
        names = SWEPT_PARAMETERS if axis.name == "parameters" else ("",)
        for name in names:
            for level in axis.levels:
                if name and scaled(params, name, level) is None:
                    unphysical.setdefault(name, []).append(level)
                    continue
                for trial in range(trials if axis.random else 1):
                    jobs += [Case(axis.name, name, level, trial, n) for n in transitions]
    return jobs, unphysical


def describe(case: Case) -> str:
    """A job by name, for errors: 'delay 7 ms, transition 3 (trial 0)'."""
    axis = get_axis(case.axis)
    what = f"{case.parameter} " if case.parameter else ""
    return (
        f"{case.axis} {what}{case.level:g} {axis.unit}, transition {case.transition} "
        f"(trial {case.trial})"
    )


def run_robustness(
    inputs: RobustnessInputs,
    axes: Sequence[Axis],
    trials: int,
    workers: int,
    scheduler: str | Scheduler = "local",
    progress=print,
) -> tuple[list[CaseResult], dict[str, list[float]]]:
    """Every job of `axes` on `scheduler` (rdip.experiment.studies.executors; the same results on
    each): (the results in job order, the parameter levels not flown)."""
    if isinstance(scheduler, str):
        scheduler = parse_scheduler(scheduler)
    choose_loop(
        inputs.loop, "builtin", next(iter(inputs.schedules.values()))
    )  # a bad choice fails here, not on every worker
    jobs, unphysical = cases(axes, list(inputs.schedules), trials, inputs.params)
    results = run_jobs(fly_case, inputs, jobs, scheduler, workers, describe, progress)
    return results, unphysical


def benchmark_settings(schedules: dict[int, Schedule], choices, loop: str = "auto") -> dict:
    """What robustness.json records of how each transition was flown and judged; `choices`
    the design the gains were made with (rdip.design.Design)."""
    from rdip.experiment.flight.loop import SUCCESS_TOL

    cycle = next(iter(schedules.values())).cycle
    return {
        "flight": "each transition alone: a hold at its start, the transition, the hold after "
        "it until its cycle ends; the tour's gains (rdip.experiment.studies.robustness)",
        "hold_before_s": HOLD_BEFORE,
        "cycle_s": cycle,
        "success_rule": f"over the last second of the {cycle:g} s cycle |alpha - alpha_target| "
        f"and |beta - beta_target| (mod 2 pi) < {SUCCESS_TOL:g} rad, and no fault",
        "loop": choose_loop(loop, "builtin", next(iter(schedules.values()))),
        "controller": "designed once for the nominal parameters; it compensates the rig's "
        "one-sample delay, not the delay axis's",
        "design": {"name": choices.name, "content_hash": choices.content_hash()},
    }
