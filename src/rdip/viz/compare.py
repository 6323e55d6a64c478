"""The tour flown on both plants, and how far their trajectories drift apart.

Both plants get the same perturbed parameters (the profile's mismatch drawn from the same seed,
exactly as `rdip.experiment.tour.run.run_tour` draws them), the same schedule and a fresh controller each;
the only difference is who integrates the mechanics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdip.core.equilibria import wrap_angle
from rdip.core.params import Params
from rdip.experiment.flight.loop import ExperimentLog, run_experiment, transition_metrics
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Schedule
from rdip.rig.kinds import make_plant
from rdip.rig.plant import PlantProfile, perturbed_params

THRESHOLDS = (1e-9, 1e-6, 1e-3, 1e-2)  # rad, for the first time the angles differ by this much


@dataclass(frozen=True)
class TourComparison:
    """logs[kind], metrics[kind] for kind in ('builtin', 'mujoco'); `diff` (K, 7) = x_mujoco -
    x_builtin (angles wrapped to (-pi, pi]); `first_exceed[thr]` the first time [s] at which
    max(|d theta|, |d alpha|, |d beta|) > thr (None: never)."""

    plant_params: Params
    logs: dict[str, ExperimentLog]
    metrics: dict[str, list[dict]]
    diff: np.ndarray
    first_exceed: dict[float, float | None]

    def per_transition(self, schedule: Schedule, cycle: float | None = None) -> list[dict]:
        """Per transition cycle (start to start + `cycle` [s], default `schedule.cycle`): max
        |difference| of each state."""
        rows = []
        dt = schedule.dt
        cycle = schedule.cycle if cycle is None else cycle
        for ph in schedule.phases:
            if ph.kind != "transition":
                continue
            a = ph.start
            b = min(int(round((ph.start * dt + cycle) / dt)), schedule.n_steps)
            d = np.abs(self.diff[a:b])
            rows.append({"number": ph.transition, **_maxima(d)})
        return rows

    def overall(self) -> dict:
        return _maxima(np.abs(self.diff))


_NAMES = ("theta", "alpha", "beta", "theta_dot", "alpha_dot", "beta_dot", "int_theta")


def _maxima(d: np.ndarray) -> dict:
    return {f"max_abs_d_{n}": float(d[:, i].max()) for i, n in enumerate(_NAMES)}


def compare_plants(
    schedule: Schedule,
    params: Params,
    profile: PlantProfile,
    x0: np.ndarray,
    seed: int,
    kinds: tuple[str, str] = ("builtin", "mujoco"),
) -> TourComparison:
    """Fly the schedule on both plants (same seed, same perturbed parameters)."""
    logs, metrics = {}, {}
    plant_params = None
    for kind in kinds:
        rng = np.random.default_rng(seed)
        plant_params = perturbed_params(params, profile.mismatch, rng)
        plant = make_plant(kind, plant_params, profile, x0, rng)
        ctl = TransitionController(schedule, delay_steps=profile.delay_steps)
        logs[kind] = run_experiment(schedule, plant, ctl, profile)
        metrics[kind] = transition_metrics(logs[kind], schedule)
    a, b = (logs[k].x_true for k in kinds)
    diff = b - a
    diff[:, :3] = wrap_angle(diff[:, :3])
    ang = np.abs(diff[:, :3]).max(axis=1)
    first = {}
    for thr in THRESHOLDS:
        idx = np.flatnonzero(ang > thr)
        first[thr] = float(logs[kinds[0]].t[idx[0]]) if idx.size else None
    return TourComparison(plant_params, logs, metrics, diff, first)
