"""Fly a schedule on a simulated rig, in the loop chosen: the one flight every experiment makes
(the tour of `rdip run`, a Monte Carlo trial, a benchmark job, a fault case).

`fly` builds the controller (or takes the one given), the plant (`rdip.rig.kinds.make_plant`)
and runs the Python loop (rdip.experiment.flight.loop, the reference) or the compiled one
(rdip.experiment.flight.compiled: the same log to the last bit, built-in plant only)."""

from __future__ import annotations

import numpy as np

from rdip.core.params import Params
from rdip.experiment.flight.compiled import choose_loop, run_experiment_compiled
from rdip.experiment.flight.loop import ExperimentLog, run_experiment
from rdip.feedback.controller import TransitionController
from rdip.feedback.schedule import Schedule
from rdip.rig.kinds import make_plant
from rdip.rig.plant import PlantProfile


def fly(
    schedule: Schedule,
    plant_params: Params,
    profile: PlantProfile,
    x0: np.ndarray,
    rng: np.random.Generator,
    controller: TransitionController | None = None,
    plant_kind: str = "builtin",
    loop: str = "auto",
    progress=None,
) -> ExperimentLog:
    """The log of `schedule` flown from the true state x0 (7,) on a `plant_kind` rig with
    `plant_params` and `profile`; `rng` draws the plant's noise (encoder offsets and noise).
    `loop`: 'auto' (compiled where it can be), 'compiled' or 'python'; `progress(k, n)` is
    called every simulated second by the Python loop."""
    if controller is None:
        controller = TransitionController(schedule, delay_steps=profile.delay_steps)
    if choose_loop(loop, plant_kind, schedule) == "compiled":
        return run_experiment_compiled(schedule, plant_params, profile, x0, rng, controller)
    plant = make_plant(plant_kind, plant_params, profile, x0, rng)
    return run_experiment(schedule, plant, controller, profile, progress)
