"""The fault-injection cases of `rdip faults` (docs/reference/reliability.md#fault-injection) and their
flight: `FAULT_CASES` is the table `rdip faults` prints; `fly_fault_case` flies one case on the
paper's rig (profile rig, seeded) through one transition and measures the supervisor's reaction,
the peak |theta| after the fault and the time until the arm is at rest. The plant and file
faults themselves are in rdip.rig.faults.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.rig.faults import (
    ActuatorSaturation,
    DroppedCommand,
    DroppedMeasurement,
    EncoderJump,
    FrozenEncoder,
    scaled_params,
)

JUMP_COUNTS = 200  # the encoder jumps of the table (theta 0.063 rad, alpha 0.15, beta 0.31)
SMALL_JUMP_COUNTS = 20  # one below the gate (beta: 0.031 rad)
SATURATION_FRACTION = 0.25  # the drive's limit drops to 25 % (30 rad/s^2 for the rig's 120)
PARAMS_FACTOR = 1.2  # the parameter file 20 % off ...
PARAMS_FIELDS = ("l1", "l2", "M2")  # ... on the CoM distances and pendulum 2's mass
STOP_BOUND_S = 1.0  # the stated bound: the arm is at rest within 1 s of the fault being found
# ... and stays at rest: its true rate after the drive is disabled stays below RESIDUAL_RATE.
# The supervisor stops below REST_RATE (0.05 rad/s) on its own estimate; dead-reckoning, it is
# off by the drive's 3 ms lag times the acceleration at the last trusted reading (0.003 |u|).
# Measured: 0.03 rad/s at most.
RESIDUAL_RATE = 0.2  # rad/s


@dataclass(frozen=True)
class FaultCase:
    """One row of the table. `kind`: 'none' (the fault-free reference), 'plant' (`wrap(plant,
    at, profile)` builds the faulty plant), 'params' (the controller is built from a parameter
    file off by PARAMS_FACTOR on PARAMS_FIELDS) or 'trajectory' (the transition's slot holds
    transition `other`'s trajectory)."""

    name: str
    what: str
    kind: str
    wrap: Callable | None = None
    other: int | None = None
    where: str = "transition"


def _plant_case(name: str, what: str, wrap: Callable, where: str = "transition") -> FaultCase:
    return FaultCase(name, what, "plant", wrap, where=where)


FAULT_CASES: tuple[FaultCase, ...] = (
    FaultCase("none", "no fault (the reference)", "none"),
    _plant_case(
        "theta-jump",
        f"theta encoder jumps +{JUMP_COUNTS} counts",
        lambda p, at, prof: EncoderJump(p, at, "theta", JUMP_COUNTS),
    ),
    _plant_case(
        "alpha-jump",
        f"alpha encoder jumps +{JUMP_COUNTS} counts",
        lambda p, at, prof: EncoderJump(p, at, "alpha", JUMP_COUNTS),
    ),
    _plant_case(
        "beta-jump",
        f"beta encoder jumps +{JUMP_COUNTS} counts",
        lambda p, at, prof: EncoderJump(p, at, "beta", JUMP_COUNTS),
    ),
    _plant_case(
        "beta-small-jump",
        f"beta encoder jumps +{SMALL_JUMP_COUNTS} counts",
        lambda p, at, prof: EncoderJump(p, at, "beta", SMALL_JUMP_COUNTS),
    ),
    _plant_case(
        "theta-frozen", "theta encoder frozen", lambda p, at, prof: FrozenEncoder(p, at, "theta")
    ),
    _plant_case(
        "alpha-frozen", "alpha encoder frozen", lambda p, at, prof: FrozenEncoder(p, at, "alpha")
    ),
    _plant_case(
        "beta-frozen", "beta encoder frozen", lambda p, at, prof: FrozenEncoder(p, at, "beta")
    ),
    _plant_case(
        "theta-frozen-hold",
        "theta encoder frozen",
        lambda p, at, prof: FrozenEncoder(p, at, "theta"),
        where="hold",
    ),
    _plant_case(
        "alpha-frozen-hold",
        "alpha encoder frozen",
        lambda p, at, prof: FrozenEncoder(p, at, "alpha"),
        where="hold",
    ),
    _plant_case(
        "dropped-measurement",
        "one sample dropped (stale reading)",
        lambda p, at, prof: DroppedMeasurement(p, at),
    ),
    _plant_case(
        "dropped-command",
        "one command dropped (drive holds the last)",
        lambda p, at, prof: DroppedCommand(p, at),
    ),
    _plant_case(
        "saturation",
        f"drive limit drops to {100 * SATURATION_FRACTION:g} %",
        lambda p, at, prof: ActuatorSaturation(p, at, SATURATION_FRACTION * prof.accel_limit),
    ),
    FaultCase(
        "params-off",
        f"parameter file {100 * (PARAMS_FACTOR - 1):g} % off ({', '.join(PARAMS_FIELDS)})",
        "params",
    ),
    FaultCase("wrong-trajectory", "trajectory file of transition {other}", "trajectory", other=0),
)


def fault_case(name: str) -> FaultCase:
    for c in FAULT_CASES:
        if c.name == name:
            return c
    raise RdipError(
        f"unknown fault case {name!r} (expected one of {', '.join(c.name for c in FAULT_CASES)})"
    )


@dataclass
class FaultResult:
    """What one case did. Times in s from the start of the flight; `detected_s` None when the
    supervisor never faulted (rode through); `refused` the one-line refusal when the schedule
    was refused before flying. Peak |theta| and the rates are of the rig's true state."""

    case: FaultCase
    what: str
    injected_s: float | None
    injected_in: str
    detected_s: float | None = None
    reason: str | None = None
    refused: str | None = None
    peak_abs_theta_rad: float | None = None
    theta_limit_rad: float | None = None
    at_rest_s: float | None = None
    residual_rate_rad_s: float | None = None
    brake_u_max: float | None = None
    arm_rate_source: str | None = None
    success: bool | None = None
    max_alpha_error_rad: float | None = None
    max_beta_error_rad: float | None = None
    problems: list[str] = field(default_factory=list)
    log: object = None  # the ExperimentLog (keep_log)
    schedule: object = None

    @property
    def reaction_ms(self) -> float | None:
        if self.detected_s is None or self.injected_s is None:
            return None
        return 1000.0 * (self.detected_s - self.injected_s)

    @property
    def rest_after_s(self) -> float | None:
        """From the fault being found to the arm at rest (the drive disabled)."""
        if self.at_rest_s is None or self.detected_s is None:
            return None
        return self.at_rest_s - self.detected_s

    @property
    def verdict(self) -> str:
        if self.problems:
            return "FAIL: " + "; ".join(self.problems)
        if self.refused:
            return "refused before flying"
        if self.detected_s is None:
            if self.case.kind == "none":
                return "reference"
            return "rode through" + ("" if self.success else ", transition failed (within limits)")
        return "safe stop"


HOLD_INJECTION_S = 1.0  # s into the hold after the transition


def injection_step(schedule, number: int, where: str = "transition") -> int:
    """Where a case injects its fault: 'transition', the step of transition `number` where
    its reference turns the arm fastest (the longest stop for the brake); 'hold',
    HOLD_INJECTION_S into the hold after it."""
    i = [p.kind == "transition" and p.transition == number for p in schedule.phases].index(True)
    ph = schedule.phases[i]
    if where == "hold":
        return schedule.phases[i + 1].start + int(round(HOLD_INJECTION_S / schedule.dt))
    return ph.start + int(np.argmax(np.abs(ph.x_ref[: ph.n, 3])))


def fly_fault_case(
    case: FaultCase,
    catalogue,
    number: int,
    trajectories: dict,
    params: Params,
    seed: int = 1,
    solve: Callable[[Params], dict] | None = None,
    first_start: float = 1.0,
    cycle: float = 8.0,
    at: int | None = None,
    controller_kw: dict | None = None,
    keep_log: bool = False,
) -> FaultResult:
    """Fly transition `number` alone (a hold of `first_start` s before it, its cycle of `cycle`
    s) on the paper's rig (profile rig, parameters within +-3 % drawn from `seed`) with `case`
    injected at step `at` (default `injection_step`). `trajectories[n]`: the solved trajectory
    of transition n (the wrong-trajectory case takes another's); `solve(params)` solves
    transition `number` for other parameters (the params-off case). `controller_kw`: options
    of the TransitionController (the brake's tau, ...); `keep_log`: keep the flight's
    ExperimentLog and schedule in the result."""
    from rdip.experiment.flight.loop import run_experiment, transition_metrics
    from rdip.feedback.controller import TransitionController
    from rdip.feedback.schedule import CYCLE, ScheduleError, build_schedule
    from rdip.feedforward.catalogue import Catalogue
    from rdip.rig.kinds import make_plant
    from rdip.rig.plant import PROFILES, perturbed_params

    profile = PROFILES["rig"]
    tr = catalogue.get(number)
    one = Catalogue(f"transition {number}", (tr,), catalogue.source)
    trajs = {number: trajectories[number]}
    ctl_params = params
    what = case.what
    if case.kind == "params":
        ctl_params = scaled_params(params, PARAMS_FACTOR, PARAMS_FIELDS)
        if solve is None:
            raise ValueError("the params-off case needs `solve`")
        trajs = {number: solve(ctl_params)[number]}
    elif case.kind == "trajectory":
        other = case.other or other_transition(catalogue, number)
        if other == number:
            raise RdipError(
                f"{catalogue.source}: the wrong-trajectory case needs a second transition"
            )
        what = case.what.format(other=other)
        trajs = {number: trajectories[other]}

    try:
        schedule = build_schedule(
            one,
            trajs,
            ctl_params,
            quantised=profile.quantise,
            noise_std=profile.noise_std,
            first_start=first_start,
            cycle=cycle,
        )
    except ScheduleError as e:
        return FaultResult(case, what, 0.0, "before the flight", refused=str(e))
    if at is None:
        at = injection_step(schedule, number, case.where)
    rng = np.random.default_rng(seed)
    plant_params = perturbed_params(params, profile.mismatch, rng)
    plant = make_plant("builtin", plant_params, profile, tr.x0, rng)
    if case.kind == "plant":
        plant = case.wrap(plant, at, profile)
    ctl = TransitionController(schedule, delay_steps=profile.delay_steps, **(controller_kw or {}))
    log = run_experiment(schedule, plant, ctl, profile)
    (m,) = transition_metrics(log, schedule, cycle=min(cycle, CYCLE))  # the tour's rule
    dt = schedule.dt
    ph, _ = schedule.at(at)
    injected_in = {"none": "-", "params": "the whole flight"}.get(case.kind, ph.label)
    res = FaultResult(
        case,
        what,
        round(at * dt, 9) if case.kind == "plant" else None,
        injected_in,
        success=bool(m["success"]),
        max_alpha_error_rad=m["max_abs_alpha_error_rad"],
        max_beta_error_rad=m["max_abs_beta_error_rad"],
    )
    f = log.fault
    k_from = at if case.kind == "plant" else 0
    res.peak_abs_theta_rad = float(np.abs(log.x_true[k_from:, 0]).max())
    res.theta_limit_rad = ph.theta_max + ctl.theta_margin
    if f is not None:
        res.detected_s, res.reason = f["time_s"], f["reason"]
        res.theta_limit_rad = f["theta_limit_rad"]
        res.at_rest_s = f["at_rest_s"]
        res.brake_u_max, res.arm_rate_source = f["brake_u_max"], f["arm_rate_source"]
        if f["at_rest_s"] is not None:
            k_rest = int(round(f["at_rest_s"] / dt))
            res.residual_rate_rad_s = float(np.abs(log.x_true[k_rest:, 3]).max())
    res.problems = _problems(res, case)
    if keep_log:
        res.log, res.schedule = log, schedule
    return res


def other_transition(catalogue, number: int) -> int:
    """The transition whose trajectory the wrong-trajectory case puts in `number`'s slot: the
    next in flight order (it starts where `number` ends, so it cannot fit)."""
    trs = catalogue.transitions
    i = [t.number for t in trs].index(number)
    return trs[(i + 1) % len(trs)].number


def _problems(res: FaultResult, case: FaultCase) -> list[str]:
    out = []
    if res.refused:
        return out
    if res.peak_abs_theta_rad is not None and res.peak_abs_theta_rad > res.theta_limit_rad:
        out.append(
            f"peak |theta| {res.peak_abs_theta_rad:.3f} rad > limit + margin "
            f"{res.theta_limit_rad:g} rad"
        )
    if res.detected_s is None:
        return out
    if case.kind == "none":
        out.append("a fault without a fault injected")
    if res.rest_after_s is None:
        out.append("the arm was not at rest when the flight ended")
    elif res.rest_after_s > STOP_BOUND_S:
        out.append(f"at rest only after {res.rest_after_s:.2f} s > {STOP_BOUND_S:g} s")
    if res.residual_rate_rad_s is not None and res.residual_rate_rad_s > RESIDUAL_RATE:
        out.append(f"the arm still turns at {res.residual_rate_rad_s:.2f} rad/s after the stop")
    return out
