"""The plan of a tour, before any plant: the verified trajectories of the catalogue (solved
inside the design's margins, kept by its candidate rule, or taken from the cache), the hold and
tracking gains of the design, and the 1 kHz schedule built from them (`plan_tour`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from rdip.core.errors import RdipError
from rdip.core.params import Params
from rdip.design.apply import (
    candidate_rule,
    holds_for,
    schedule_options,
    tracking_for,
    unmatched_margins,
    with_margins,
)
from rdip.design.file import Design, load_design
from rdip.design.price import feedforward_price, needs_price, price_text
from rdip.feedback.hold import HoldGains
from rdip.feedback.schedule import Schedule, build_schedule
from rdip.feedback.tracking import TrackingGains
from rdip.feedforward.batch import BatchItem, solve_transitions
from rdip.feedforward.catalogue import Catalogue
from rdip.feedforward.pipeline import SolverSettings


@dataclass(frozen=True)
class TourPlan:
    """What flies a tour, before any plant: the verified trajectories (`items`, in catalogue
    order), the hold gains by equilibrium name, the tracking gains by transition number and the
    1 kHz schedule built from them as `design` says; `timings` of the feedforward and the gain
    design [s]; `price` the feedforward's energy price (rdip.design.price; None: no price)."""

    params: Params
    catalogue: Catalogue
    items: list[BatchItem]
    holds: dict[str, HoldGains]
    tracking: dict[int, TrackingGains]
    schedule: Schedule
    timings: dict
    design: Design = field(default_factory=Design)
    price: list[dict] | None = None

    @property
    def trajectories(self) -> dict:
        """{number: the knot Trajectory the schedule flies}."""
        return {it.stored.number: it.stored.knots for it in self.items}


def plan_tour(
    params: Params,
    catalogue: Catalogue,
    settings: SolverSettings,
    cache_dir: Path | None,
    workers: int,
    quantised: bool,
    noise_std: float = 0.0,
    continuous_gains: bool = True,
    progress=print,
    design: Design | None = None,
) -> TourPlan:
    """Solve (or load) the catalogue's trajectories, compute every gain and build the schedule,
    all as `design` says (default: the default design). The feedforward is solved inside the
    design's margins; the controller keeps the catalogue's limits. `quantised` / `noise_std`
    [rad]: what the estimator's measurement noise assumes."""
    design = load_design() if design is None else design
    problems = catalogue.chain_problems()
    if problems:
        raise RdipError(f"{catalogue.source}: the flight order does not chain: {problems[0]}")
    for n in unmatched_margins(catalogue, design.feedforward):
        progress(
            f"design '{design.name}': its margins for transition {n} do not apply "
            f"({catalogue.source} has no transition {n})"
        )
    timings = {}
    t0 = time.perf_counter()
    items, price = solve_feedforward(
        params, catalogue, settings, cache_dir, workers, progress, design
    )
    timings["feedforward_s"] = time.perf_counter() - t0
    trajs = {it.stored.number: it.stored.knots for it in items}
    t1 = time.perf_counter()
    holds = holds_for(design, params)
    tracking = tracking_for(
        catalogue, trajs, params, design, holds, continuous_gains, workers, cache=cache_dir
    )
    schedule = build_schedule(
        catalogue,
        trajs,
        params,
        tracking=tracking,
        holds=holds,
        options=schedule_options(design),
        quantised=quantised,
        noise_std=noise_std,
    )
    timings["gain_design_s"] = time.perf_counter() - t1
    progress(
        f"designed hold LQR at {len(holds)} equilibria, TVLQR gains (discrete"
        f"{' and continuous' if continuous_gains else ''}) and Kalman tables for "
        f"{len(catalogue)} transitions in {timings['gain_design_s']:.2f} s"
    )
    return TourPlan(params, catalogue, items, holds, tracking, schedule, timings, design, price)


def solve_feedforward(
    params: Params,
    catalogue: Catalogue,
    settings: SolverSettings,
    cache_dir: Path | None,
    workers: int,
    progress,
    design: Design,
) -> tuple[list[BatchItem], list[dict] | None]:
    """The trajectories of `design` (solved inside its margins, by its candidate rule, or taken
    from the cache) and, when the design asks for it, their price against the lowest-energy
    solves (None otherwise): (batch items in catalogue order, price)."""
    items = solve_transitions(
        list(with_margins(catalogue, design.feedforward)),
        params,
        settings,
        cache_dir,
        workers,
        progress=progress,
        choose=candidate_rule(design, params),
    )
    price = None
    if needs_price(design):
        price = feedforward_price(catalogue, items, params, settings, cache_dir, workers, progress)
        progress(price_text(price))
    return items, price
