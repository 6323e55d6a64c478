"""What a `Design` does to the pipeline, in one place: the limits the feedforward is solved
within, the rule that keeps one of several verified solutions, the LQ gains of the holds and
of the tracking, and the controller's options of the schedule (`schedule_options`, which the
tour, the benchmark and the exports all build their schedules with; the fault cases fly the
paper's design)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rdip.core.params import Params
from rdip.design.file import Design
from rdip.design.schema import Feedforward
from rdip.feedforward.catalogue import Catalogue, Limits


def tightened(limits: Limits, ff: Feedforward, number: int) -> Limits:
    """Transition `number`'s limits with the design's margins for it taken off theta,
    theta_dot and u."""
    m_theta, m_theta_dot, m_u = ff.margins(number)
    return replace(
        limits,
        theta_max=limits.theta_max * (1.0 - m_theta),
        theta_dot_max=limits.theta_dot_max * (1.0 - m_theta_dot),
        u_max=limits.u_max * (1.0 - m_u),
    )


def with_margins(catalogue: Catalogue, ff: Feedforward) -> Catalogue:
    """The catalogue the feedforward is solved for (the same catalogue without margins)."""
    if not ff.has_margins:
        return catalogue
    trs = tuple(tr.with_(limits=tightened(tr.limits, ff, tr.number)) for tr in catalogue)
    return replace(catalogue, transitions=trs)


def unmatched_margins(catalogue: Catalogue, ff: Feedforward) -> list[int]:
    """The transition numbers the design gives margins of their own that `catalogue` lacks."""
    have = {tr.number for tr in catalogue}
    return [n for n, _ in ff.transitions if n not in have]


@dataclass(frozen=True)
class TubeRule:
    """Keep the verified solution whose linearised closed loop strays least under parameter
    errors (rdip.feedback.sensitivity.tube_measure), with the design's tracking weights and
    terminal weight at `params`. Picklable: it travels to the solve workers."""

    params: Params
    q_hold: tuple[float, ...]
    r_hold: float
    q_track: tuple[float, ...]
    r_track: float
    terminal_scale: float
    max_price: float = 1.0  # only solutions within (1 + max_price) x the cheapest verified

    def key(self) -> dict:
        """What the kept solution depends on (part of the solve cache's key)."""
        return {
            "rule": "tube",
            "q_hold": list(self.q_hold),
            "r_hold": self.r_hold,
            "q_track": list(self.q_track),
            "r_track": self.r_track,
            "terminal_scale": self.terminal_scale,
            "max_price": self.max_price,
        }

    def score(self, transition, trajectory) -> dict:
        """The tube of `trajectory` flown for `transition` (smaller `measure` is better)."""
        from rdip.feedback.hold import hold_gains
        from rdip.feedback.sensitivity import closed_loop_sensitivity, tube_measure
        from rdip.feedback.tracking import discrete_tracking

        hd = hold_gains(
            transition.end, self.params, Q=np.diag(self.q_hold), R=np.array([[self.r_hold]])
        )
        Q, R = np.diag(self.q_track), np.array([[self.r_track]])
        _, K, Ad, Bd, _ = discrete_tracking(
            trajectory, self.params, self.terminal_scale * hd.P_d, Q=Q, R=R
        )
        X = closed_loop_sensitivity(trajectory, self.params, K, Ad, Bd)
        return tube_measure(trajectory, transition.limits.theta_max, X)


def candidate_rule(design: Design, params: Params) -> TubeRule | None:
    """None for the energy rule (the pipeline's own: cheapest verified), else the tube rule."""
    if design.feedforward.candidate == "energy":
        return None
    return TubeRule(
        params,
        tuple(design.hold.q),
        design.hold.r,
        tuple(design.tracking.q),
        design.tracking.r,
        design.tracking.terminal_scale,
        design.feedforward.max_price,
    )


def adaptive_settings(design: Design):
    """The adaptive tracking of `design` (rdip.feedback.adaptive), or None when it has none."""
    from rdip.feedback.adaptive import AdaptiveSettings

    est = design.estimator
    if not est.adaptive:
        return None
    return AdaptiveSettings(
        est.parameter_directions,
        est.parameter_level,
        tuple(est.parameter_rate_noise),
        design.tracking.Q,
        float(design.tracking.r),
        design.tracking.terminal_scale,
        est.parameter_bound,
    )


def schedule_options(design: Design):
    """The controller's options of `design` beyond its gains (rdip.feedback.schedule)."""
    from rdip.feedback.schedule import ScheduleOptions

    ctl = design.controller
    return ScheduleOptions(
        rate_noise=tuple(design.estimator.rate_noise),
        command_limit=ctl.command_limit,
        drive_limit=ctl.drive_limit,
        drive_lag=ctl.drive_lag,
        latency_max=ctl.latency_max,
        coulomb_compensation=design.hold.coulomb_compensation,
        adaptive=adaptive_settings(design),
    )


def holds_for(design: Design, params: Params, dt: float | None = None) -> dict:
    """The LQ hold of `design` at every equilibrium, by name."""
    from rdip.core.equilibria import equilibria
    from rdip.core.hardware import SAMPLE_PERIOD
    from rdip.feedback.hold import hold_gains

    dt = SAMPLE_PERIOD if dt is None else dt
    out = {}
    for ep in equilibria(2):
        try:
            h = hold_gains(ep, params, Q=design.hold.Q, R=design.hold.R, dt=dt)
        except (np.linalg.LinAlgError, ValueError) as e:
            raise _gain_error(design, "hold", f"the hold at {ep.name}", e) from None
        worst = float(np.max(np.abs(h.poles_d)))
        if not worst < 1.0:
            why = f"its loop is not asymptotically stable, largest |z| = {worst:.9g}"
            raise _gain_error(design, "hold", f"the hold at {ep.name}", ValueError(why))
        out[ep.name] = h
    return out


def _gain_error(design: Design, section: str, where: str, e: Exception):
    """A gain design that failed, in one line: where, with which weights, what to try."""
    from rdip.design.fields import DesignError

    w = getattr(design, section)
    return DesignError(
        f"design '{design.name}': the LQ design of {where} failed ({str(e).splitlines()[0]}) "
        f"with [{section}] q = {list(w.q)}, r = {w.r:g}: give the arm (theta, theta_dot, "
        "int_theta) a weight, or try weights nearer the paper's (`rdip design --design paper`)"
    )


def _tracking(args):
    from rdip.feedback.tracking import tracking_gains

    traj, params, H_c, H_d, continuous, Q, R, dt = args
    return tracking_gains(traj, params, H_c, H_d, dt=dt, continuous=continuous, Q=Q, R=R)


def _all_tracking(jobs, numbers, continuous, workers, design):
    from rdip.core.processes import process_pool

    try:
        if continuous and workers > 1:  # the DRE takes seconds per transition; the rest is cheap
            with process_pool(workers) as pool:
                return dict(zip(numbers, pool.map(_tracking, jobs), strict=True))
        out = {}
        for n, job in zip(numbers, jobs, strict=True):
            out[n] = _tracking(job)
        return out
    except (np.linalg.LinAlgError, ValueError) as e:
        where = "a transition" if continuous and workers > 1 else f"transition {n}"
        raise _gain_error(design, "tracking", where, e) from None


def tracking_for(
    catalogue: Catalogue,
    trajectories: dict,
    params: Params,
    design: Design,
    holds: dict,
    continuous: bool = False,
    workers: int = 1,
    dt: float | None = None,
    cache: Path | None = None,
) -> dict:
    """The time-varying LQ gains of `design` along every transition's trajectory (terminal
    weight: terminal_scale x the end equilibrium's hold Riccati matrix), by number. `cache`:
    the solve cache folder, whose tracking gains cache (rdip.feedback.gains_cache) answers the
    transitions computed before with the same inputs; None: compute them all."""
    from rdip.core.hardware import SAMPLE_PERIOD
    from rdip.feedback import gains_cache

    dt = SAMPLE_PERIOD if dt is None else dt
    w, s = design.tracking, design.tracking.terminal_scale
    jobs = []
    for tr in catalogue:
        hd = holds[tr.end.name]
        jobs.append(
            (trajectories[tr.number], params, s * hd.P_c, s * hd.P_d, continuous, w.Q, w.R, dt)
        )
    numbers = [tr.number for tr in catalogue]
    out = {n: gains_cache.lookup(cache, job) for n, job in zip(numbers, jobs, strict=True)}
    todo = [(n, job) for n, job in zip(numbers, jobs, strict=True) if out[n] is None]
    if todo:
        fresh = _all_tracking([j for _, j in todo], [n for n, _ in todo], continuous, workers,
                              design)  # fmt: skip
        for n, job in todo:
            gains_cache.store(cache, job, fresh[n])
            out[n] = fresh[n]
    return out
