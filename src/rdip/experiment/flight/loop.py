"""The closed-loop experiment: the whole tour of a catalogue at 1 kHz on a plant (the paper's
Figure 11 is its 65 s, 12-transition tour).

The loop steps an integer index k (t = k dt): measure -> controller -> (delay) -> plant. The
delay is the profile's `loop_delay`: one sample of computation delay (which the controller
compensates) plus `extra_delay_steps` it does not know of, a ring buffer of the commands not yet
applied (zeros at the start).
A transition succeeds when, over the last second of its cycle (`Schedule.cycle`), |alpha - alpha_target| and
|beta - beta_target| (modulo 2 pi) stay below 0.05 rad and the supervisor never faulted.

On a fault the controller brakes the arm (rdip.feedback.controller, docs/reference/reliability.md): the
loop applies its brake commands like any other (through the same computation delay) and, once
the controller has disabled the drive (`drive_enabled` False, mode 'stopped'), applies 0. The
log's `fault` record says when and why, when the brake started and when the arm was at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdip.core.equilibria import wrap_angle
from rdip.core.model import NX
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Schedule
from rdip.feedback.supervisor import SAFE_STOP_MODES
from rdip.rig.plant import Plant, PlantProfile

SUCCESS_TOL = 0.05  # rad
# The mode names, by the index experiment.csv's mode column holds (modes.json lists them); new
# modes go at the end so older run folders keep their meaning.
MODES = ("hold", "transition", "fault", "brake", "stopped")
FAULT_MODES = tuple(MODES.index(m) for m in SAFE_STOP_MODES)  # fault found, braking, at rest


@dataclass(frozen=True)
class ExperimentLog:
    """Per step k = 0..K-1 (t = k dt): y measured angles (K, 3); x_true (K, 7); x_est (K, 7);
    x_ref (K, 7); u command (K,) and u_actual (K,) [rad/s^2]; mode index into MODES (K,);
    transition number active (K,) (0 during holds); `fault` the safe-stop record
    (`fault_record`), None without a fault."""

    t: np.ndarray
    y: np.ndarray
    x_true: np.ndarray
    x_est: np.ndarray
    x_ref: np.ndarray
    u: np.ndarray
    u_actual: np.ndarray
    mode: np.ndarray
    transition: np.ndarray
    fault_reason: str | None
    fault: dict | None = None


def run_experiment(
    schedule: Schedule,
    plant: Plant,
    controller: TransitionController,
    profile: PlantProfile,
    progress=None,
) -> ExperimentLog:
    """Run every step of the schedule. `progress(k, n)` is called about every simulated second."""
    n = schedule.n_steps
    t = np.arange(n) * schedule.dt
    y_log = np.empty((n, 3))
    xt, xe, xr = np.empty((n, NX)), np.empty((n, NX)), np.empty((n, NX))
    u_log, ua_log = np.empty(n), np.empty(n)
    mode = np.empty(n, dtype=np.int8)
    trn = np.zeros(n, dtype=np.int16)
    mode_index = {m: i for i, m in enumerate(MODES)}
    delay = profile.loop_delay
    pending = np.zeros(max(delay, 1))  # ring buffer: pending[k % delay] is due at step k
    every = int(round(1.0 / schedule.dt))
    for k in range(n):
        y = plant.measure()
        xt[k] = plant.state
        ua_log[k] = plant.u_actual
        u = controller.step(k, y)
        y_log[k], xe[k], xr[k] = y, controller.x_est, controller.x_ref
        u_log[k] = u
        mode[k] = mode_index[controller.mode]
        ph, _ = schedule.at(k)
        trn[k] = ph.transition or 0
        if delay:
            applied = float(pending[k % delay])
            pending[k % delay] = u
        else:
            applied = u
        if not controller.drive_enabled:
            applied = 0.0  # the drive is off: a real loop disables it here
        plant.step(applied)
        if progress is not None and k % every == 0:
            progress(k, n)
    fault = fault_record(controller, xt)
    return ExperimentLog(
        t, y_log, xt, xe, xr, u_log, ua_log, mode, trn, controller.fault_reason, fault
    )


def fault_record(controller: TransitionController, x_true: np.ndarray) -> dict | None:
    """The run's safe stop as summary.json records it: time_s (the fault was found), reason,
    phase, brake_start_s (the first brake command applies), at_rest_s (the arm was at rest and
    the drive disabled; None if the run ended first), peak_abs_theta_after_fault_rad (of the
    true arm angle from the fault on) against theta_limit_rad (the phase's limit + the
    supervisor's margin), the arm-rate source and the rate at the fault [rad/s]. None without
    a fault."""
    f = controller.fault
    if f is None:
        return None
    dt = controller.schedule.dt

    def t(k):  # a step's time, without the rounding noise of k * dt
        return round(k * dt, 9)

    return {
        "time_s": t(f.step),
        "reason": f.reason,
        "phase": f.phase,
        "brake_start_s": t(f.brake_start),
        "at_rest_s": None if f.at_rest is None else t(f.at_rest),
        # A log may end at the fault (a rig that stopped): then its last sample is the peak.
        "peak_abs_theta_after_fault_rad": float(
            np.abs(x_true[min(f.step, len(x_true) - 1) :, 0]).max()
        ),
        "theta_limit_rad": f.theta_limit,
        "brake_u_max": f.u_max,
        "arm_rate_source": f.arm_rate,
        "arm_rate_at_fault_rad_s": f.arm_rate_at_fault,
    }


def transition_metrics(
    log: ExperimentLog, schedule: Schedule, cycle: float | None = None
) -> list[dict]:
    """Per transition: tracking errors during it, the error at the end of its cycle (default
    `schedule.cycle`), peaks, and the success verdict over the last second of its cycle. A log
    that ends early (a run on a rig that stopped) fails the transitions it did not finish;
    those it never reached have None for every figure."""
    dt = schedule.dt
    cycle = schedule.cycle if cycle is None else cycle
    out = []
    fault_k = np.flatnonzero(np.isin(log.mode, FAULT_MODES))
    first_fault = int(fault_k[0]) if fault_k.size else None
    n_log = len(log.t)
    for ph in schedule.phases:
        if ph.kind != "transition":
            continue
        a, b = ph.start, min(ph.start + ph.n, n_log)
        full_end = min(int(round((ph.start * dt + cycle) / dt)), schedule.n_steps)
        cycle_end = min(full_end, n_log)
        if a >= n_log:
            out.append(_not_flown(ph, dt))
            continue
        last = slice(max(cycle_end - int(round(1.0 / dt)), a), cycle_end)
        err = wrap_angle(log.x_true[:, 1:3] - log.x_ref[:, 1:3])
        target = ph.equilibrium.state[1:3]
        end_err = wrap_angle(log.x_true[last, 1:3] - target)
        faulted = first_fault is not None and first_fault < cycle_end
        ok = bool(np.all(np.abs(end_err) < SUCCESS_TOL)) and not faulted
        ok = ok and cycle_end == full_end  # a cycle cut short is not a success
        out.append(
            {
                "number": ph.transition,
                "start_s": a * dt,
                "duration_s": ph.n * dt,
                "success": ok,
                "max_abs_alpha_error_rad": float(np.abs(err[a:b, 0]).max()),
                "max_abs_beta_error_rad": float(np.abs(err[a:b, 1]).max()),
                "end_of_cycle_alpha_error_rad": float(abs(end_err[-1, 0])),
                "end_of_cycle_beta_error_rad": float(abs(end_err[-1, 1])),
                "last_second_max_error_rad": float(np.abs(end_err).max()),
                "peak_abs_theta_rad": float(np.abs(log.x_true[a:cycle_end, 0]).max()),
                "peak_abs_u": float(np.abs(log.u[a:cycle_end]).max()),
                "faulted": faulted,
            }
        )
    return out


METRIC_FIGURES = (
    "max_abs_alpha_error_rad",
    "max_abs_beta_error_rad",
    "end_of_cycle_alpha_error_rad",
    "end_of_cycle_beta_error_rad",
    "last_second_max_error_rad",
    "peak_abs_theta_rad",
    "peak_abs_u",
)


def _not_flown(ph, dt: float) -> dict:
    """The metrics of a transition the log never reached."""
    return {
        "number": ph.transition,
        "start_s": ph.start * dt,
        "duration_s": ph.n * dt,
        "success": False,
        **dict.fromkeys(METRIC_FIGURES),
        "faulted": True,
        "flown": False,
    }
