"""What a `Design` does to the pipeline: the limits the feedforward is solved within, and the
rule that keeps one of several verified solutions."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rdip.core.params import Params
from rdip.design.design import Design, FeedforwardDesign
from rdip.feedforward.catalogue import Catalogue, Limits


def tightened(limits: Limits, ff: FeedforwardDesign, number: int) -> Limits:
    """Transition `number`'s limits with the design's margins for it taken off theta,
    theta_dot and u."""
    m_theta, m_theta_dot, m_u = ff.margins(number)
    return replace(
        limits,
        theta_max=limits.theta_max * (1.0 - m_theta),
        theta_dot_max=limits.theta_dot_max * (1.0 - m_theta_dot),
        u_max=limits.u_max * (1.0 - m_u),
    )


def with_margins(catalogue: Catalogue, ff: FeedforwardDesign) -> Catalogue:
    """The catalogue the feedforward is solved for (the same catalogue without margins)."""
    if not ff.has_margins:
        return catalogue
    trs = tuple(tr.with_(limits=tightened(tr.limits, ff, tr.number)) for tr in catalogue)
    return replace(catalogue, transitions=trs)


def unmatched_margins(catalogue: Catalogue, ff: FeedforwardDesign) -> list[int]:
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
        from rdip.feedback.hold import design_hold
        from rdip.feedback.sensitivity import closed_loop_sensitivity, tube_measure
        from rdip.feedback.tracking import discrete_tracking

        hd = design_hold(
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
        design.terminal_scale,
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
        design.terminal_scale,
        est.parameter_carry,
        est.parameter_bound,
    )


def design_holds(design: Design, params: Params, dt: float | None = None) -> dict:
    """The LQ hold of `design` at every equilibrium, by name."""
    from rdip.core.equilibria import equilibria
    from rdip.core.hardware import SAMPLE_PERIOD
    from rdip.feedback.hold import design_hold

    dt = SAMPLE_PERIOD if dt is None else dt
    return {
        ep.name: design_hold(ep, params, Q=design.hold.Q, R=design.hold.R, dt=dt)
        for ep in equilibria(2)
    }


def _tracking(args):
    from rdip.feedback.tracking import design_tracking

    traj, params, H_c, H_d, continuous, Q, R, dt = args
    return design_tracking(traj, params, H_c, H_d, dt=dt, continuous=continuous, Q=Q, R=R)


def tracking_designs(
    catalogue: Catalogue,
    trajectories: dict,
    params: Params,
    design: Design,
    holds: dict,
    continuous: bool = False,
    workers: int = 1,
    dt: float | None = None,
) -> dict:
    """The time-varying LQ design of `design` along every transition's trajectory (terminal
    weight: terminal_scale x the end equilibrium's hold Riccati matrix), by number."""
    from concurrent.futures import ProcessPoolExecutor

    from rdip.core.hardware import SAMPLE_PERIOD

    dt = SAMPLE_PERIOD if dt is None else dt
    w, s = design.tracking, design.terminal_scale
    jobs = []
    for tr in catalogue:
        hd = holds[tr.end.name]
        jobs.append(
            (trajectories[tr.number], params, s * hd.P_c, s * hd.P_d, continuous, w.Q, w.R, dt)
        )
    numbers = [tr.number for tr in catalogue]
    if continuous and workers > 1:  # the DRE takes seconds per transition; the rest is cheap
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return dict(zip(numbers, pool.map(_tracking, jobs), strict=True))
    return {n: _tracking(job) for n, job in zip(numbers, jobs, strict=True)}
