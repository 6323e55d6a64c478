"""The pipeline in a few calls, with keyword arguments and documented defaults.

    import rdip
    sols = rdip.solve([11])                       # one transition, verified   -> Solutions
    plan = rdip.plan()                            # the paper's tour, default design -> TourPlan
    run = rdip.fly(plan, seed=1)                  # 65 s at 1 kHz on the simulated rig -> RunResult
    run.write("runs/mine")                        # the run folder and report.html
    mc = rdip.montecarlo(plan, levels=[5], trials=100)      # -> MonteCarloStudy
    bench = rdip.robustness(plan, quick=True)                # -> RobustnessStudy
    h = rdip.hold("EP3", push=(0.0, 0.1, 0.0))    # a hold flown alone         -> HoldFlight

Defaults everywhere: the paper's rig (`Params()`), its 12-transition catalogue, the default
design (`adaptive`), the solver's settings (`SolverSettings()`), the solve cache
(`~/.cache/rdip/trajectories` or $RDIP_CACHE; `cache=None` solves without it), every core. A `design` is a
name, a file or a `Design`; `sets` are `--set`'s SECTION.KEY=VALUE strings. The results are the
objects the command line writes from: `RunResult.log` holds every 1 ms sample (t, y, x_true,
x_est, x_ref, u, u_actual, mode, transition), `.metrics` each transition's figures,
`.success`, `.summary()` the table `rdip run` prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rdip.core.params import Params
from rdip.design.file import Design, load_design, with_sets
from rdip.experiment.flight.loop import ExperimentLog
from rdip.experiment.studies.montecarlo import MonteCarloStudy
from rdip.experiment.studies.robustness_score import RobustnessStudy
from rdip.experiment.tour.plan import TourPlan
from rdip.experiment.tour.run import RunResult
from rdip.feedback.hold import HoldGains
from rdip.feedforward.batch import BatchItem
from rdip.feedforward.catalogue import Catalogue, load_catalogue
from rdip.feedforward.files import StoredTrajectory
from rdip.feedforward.pipeline import SolverSettings
from rdip.rig.plant import PlantProfile, get_profile

__all__ = [
    "HoldFlight",
    "Solutions",
    "fly",
    "hold",
    "montecarlo",
    "plan",
    "robustness",
    "solve",
]

_DEFAULT = object()  # "the default cache" (None: no cache)


def _quiet(_msg: str) -> None:
    pass


def _inputs(params, catalogue, design, sets, settings, cache, workers):
    from rdip.feedforward.batch import default_workers
    from rdip.feedforward.cache import default_cache_dir

    params = Params() if params is None else params
    if catalogue is None or isinstance(catalogue, str | Path):
        catalogue = load_catalogue(catalogue)
    if not isinstance(design, Design):
        design = load_design(design)
    design = with_sets(design, list(sets))
    settings = SolverSettings() if settings is None else settings
    cache = default_cache_dir() if cache is _DEFAULT else (None if cache is None else Path(cache))
    return params, catalogue, design, settings, cache, workers or default_workers()


def _profile(profile: str | PlantProfile) -> PlantProfile:
    return get_profile(profile) if isinstance(profile, str) else profile


@dataclass(frozen=True)
class Solutions:
    """Verified trajectories of some transitions: `items` in the order asked (each its stored
    trajectory and whether the cache had it)."""

    items: list[BatchItem]
    showcase: int = 11  # the transition Figure 8 of the solve folder shows (if solved)

    def __getitem__(self, number: int) -> StoredTrajectory:
        """The stored trajectory of transition `number` (`.knots` the collocation solution,
        `.sampled` its 1 kHz samples, `.meta` the sidecar, `.energy`)."""
        for it in self.items:
            if it.stored.number == number:
                return it.stored
        raise KeyError(number)

    def table(self) -> str:
        """The table `rdip solve` prints."""
        from rdip.feedforward.table import solve_table

        return solve_table(self.items)

    def write(self, out: str | Path, force: bool = False) -> None:
        """The solve folder of `rdip solve --out` (trajectory files, table, Figures 8 and 9)."""
        from rdip.feedforward.batch import write_solve_folder
        from rdip.viz.feedforward import write_solve_figures

        stored = [it.stored for it in self.items]
        figures = lambda stage: write_solve_figures(stage, stored, self.showcase)  # noqa: E731
        write_solve_folder(Path(out), self.items, self.table(), figures, force)


def _with_search(settings: SolverSettings, search: str | None) -> SolverSettings:
    """`settings` with `search` (where each solve starts), checked."""
    import dataclasses

    from rdip.core.errors import RdipError
    from rdip.feedforward.pipeline import SEARCH_MODES

    if search is None:
        return settings
    if search not in SEARCH_MODES:
        raise RdipError(f"search: expected one of {', '.join(SEARCH_MODES)}, got {search!r}")
    return dataclasses.replace(settings, search=search)


def solve(
    transitions: list[int] | None = None,
    *,
    catalogue: Catalogue | str | Path | None = None,
    params: Params | None = None,
    settings: SolverSettings | None = None,
    design: Design | str | Path | None = "paper",
    sets: tuple[str, ...] = (),
    cache: Any = _DEFAULT,
    workers: int | None = None,
    search: str | None = None,
    progress=_quiet,
) -> Solutions:
    """Solve (or take from the cache) and verify the `transitions` of the catalogue (numbers;
    None: all), inside `design`'s margins and kept by its candidate rule (default: the
    paper's, the cheapest verified motion at the catalogue's limits). `search`: "auto"
    (default), "library" or "full" (rdip.feedforward.library; overrides `settings.search`)."""
    from rdip.design.apply import candidate_rule, with_margins
    from rdip.feedforward.batch import solve_transitions

    params, catalogue, design, settings, cache, workers = _inputs(
        params, catalogue, design, sets, settings, cache, workers
    )
    settings = _with_search(settings, search)
    cat = with_margins(catalogue, design.feedforward)
    chosen = list(cat) if transitions is None else [cat.get(n) for n in transitions]
    rule = candidate_rule(design, params)
    items = solve_transitions(
        chosen, params, settings, cache, workers, False, progress, choose=rule
    )
    return Solutions(items, catalogue.showcase().number)


def plan(
    *,
    catalogue: Catalogue | str | Path | None = None,
    params: Params | None = None,
    design: Design | str | Path | None = None,
    sets: tuple[str, ...] = (),
    profile: str | PlantProfile = "rig",
    settings: SolverSettings | None = None,
    cache: Any = _DEFAULT,
    workers: int | None = None,
    continuous_gains: bool = False,
    search: str | None = None,
    progress=_quiet,
) -> TourPlan:
    """The tour's plan: the catalogue's verified trajectories, the design's hold and tracking
    gains and the 1 kHz schedule, with the estimator tuned to `profile`'s sensors (quantised
    encoders and their noise). `continuous_gains`: also the continuous Riccati gains (seconds
    per transition; for comparison only)."""
    from rdip.experiment.tour.plan import plan_tour

    params, catalogue, design, settings, cache, workers = _inputs(
        params, catalogue, design, sets, settings, cache, workers
    )
    settings = _with_search(settings, search)
    p = _profile(profile)
    return plan_tour(
        params, catalogue, settings, cache, workers, p.quantise, p.noise_std,
        continuous_gains, progress, design,
    )  # fmt: skip


def fly(
    plan: TourPlan,
    *,
    profile: str | PlantProfile = "rig",
    seed: int = 1,
    plant: str = "builtin",
    loop: str = "auto",
    progress=_quiet,
) -> RunResult:
    """The planned tour flown once on a simulated rig with `profile`'s imperfections ('rig':
    quantised encoders, one-sample delay, 3 ms lag, saturation, friction, +-3 % parameter
    mismatch drawn from `seed`; 'ideal': none). `plant`: 'builtin' or 'mujoco'; `loop`:
    'auto', 'compiled' or 'python' (the same log)."""
    from rdip.experiment.tour.run import fly_tour

    return fly_tour(plan, _profile(profile), seed, plant, loop, progress)


def montecarlo(
    plan: TourPlan,
    *,
    levels: tuple[float, ...] = (5.0,),
    trials: int = 100,
    seed: int = 0,
    profile: str | PlantProfile = "rig",
    plant: str = "builtin",
    workers: int | None = None,
    scheduler: str = "local",
    progress=_quiet,
) -> MonteCarloStudy:
    """`trials` seeded tours per level, every physical parameter of the rig drawn uniformly
    within +-level % (`rdip montecarlo`; seed 0 is the evaluation seed of the docs, the
    designs were tuned on 1000)."""
    from rdip.experiment.studies.montecarlo import default_workers, run_montecarlo, summarise

    p = _profile(profile)
    x0 = plan.catalogue.transitions[0].x0
    levels = sorted(set(levels))
    results = run_montecarlo(
        plan.schedule, plan.params, p, x0, levels, trials, seed, workers or default_workers(),
        progress, plant, scheduler,
    )  # fmt: skip
    return summarise(results, levels, [t.number for t in plan.catalogue], seed, plan.design)


def robustness(
    plan: TourPlan,
    *,
    axes: tuple[str, ...] | None = None,
    trials: int = 3,
    seed: int = 0,
    quick: bool = False,
    workers: int | None = None,
    scheduler: str = "local",
    progress=_quiet,
) -> RobustnessStudy:
    """The per-axis robustness benchmark (`rdip robustness`): each transition flown alone
    against one imperfection at a time; `axes` by name (None: all seven), `quick`: three
    levels per axis and one trial."""
    from rdip.experiment.studies.montecarlo import default_workers
    from rdip.experiment.studies.robustness import (
        RobustnessInputs,
        run_robustness,
        transition_schedules,
    )
    from rdip.experiment.studies.robustness_axes import AXES, base_profile, get_axis, quick_axis
    from rdip.experiment.studies.robustness_score import summarise

    chosen = list(AXES) if axes is None else [get_axis(a) for a in axes]
    chosen = [quick_axis(a) for a in chosen] if quick else chosen
    trials = 1 if quick else trials
    schedules = transition_schedules(plan)
    inputs = RobustnessInputs(schedules, plan.params, base_profile(), seed)
    results, unphysical = run_robustness(
        inputs, chosen, trials, workers or default_workers(), scheduler, progress
    )
    return summarise(chosen, results, unphysical, list(schedules), seed, trials, quick)


@dataclass(frozen=True)
class HoldFlight:
    """A hold flown alone: `gains` the hold's LQ gains, `log` every 1 ms sample,
    `settled` whether both pendulums ended within 0.05 rad of the equilibrium."""

    gains: HoldGains
    log: ExperimentLog
    settled: bool


def hold(
    equilibrium: str = "EP3",
    *,
    design: Design | str | Path | None = None,
    sets: tuple[str, ...] = (),
    params: Params | None = None,
    seconds: float = 5.0,
    push: tuple[float, float, float] = (0.0, 0.1, 0.0),
    profile: str | PlantProfile = "rig",
    seed: int = 1,
    u_max: float = 50.0,
    theta_max: float = 1.5,
) -> HoldFlight:
    """The design's hold of `equilibrium` (EP0..EP3) flown for `seconds` with the full
    controller (estimator, supervisor) from the equilibrium pushed by `push` [rad] on
    (theta, alpha, beta); limits `u_max` [rad/s^2], `theta_max` [rad]."""
    from rdip.core.equilibria import equilibrium_by_name, wrap_angle
    from rdip.design.apply import holds_for
    from rdip.experiment.flight.fly import fly as fly_schedule
    from rdip.feedback.schedule import hold_schedule
    from rdip.rig.plant import perturbed_params

    params = Params() if params is None else params
    d = design if isinstance(design, Design) else load_design(design)
    d = with_sets(d, list(sets))
    p = _profile(profile)
    ep = equilibrium_by_name(equilibrium)
    gains = holds_for(d, params)[ep.name]
    rate_noise = d.estimator.rate_noise
    schedule = hold_schedule(gains, seconds, u_max, theta_max, p.quantise, p.noise_std, rate_noise)
    rng = np.random.default_rng(seed)
    plant_params = perturbed_params(params, p.mismatch, rng)
    x0 = ep.state.copy()
    x0[:3] += np.asarray(push, dtype=float)
    log = fly_schedule(schedule, plant_params, p, x0, rng)
    end = wrap_angle(log.x_true[-1, 1:3] - ep.state[1:3])
    return HoldFlight(gains, log, bool(np.all(np.abs(end) < 0.05) and log.fault is None))
