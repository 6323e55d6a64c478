"""Optimal feedforward trajectories: the transition catalogue, the optimal control problem of
one transition, its direct-collocation transcriptions, initial guesses, independent verification,
the solve pipeline (explore, refine, verify, keep), batches of transitions, trajectory files and
the solve cache."""

from rdip.feedforward.catalogue import Catalogue, Limits, Transition, load_catalogue
from rdip.feedforward.pipeline import (
    FeedforwardResult,
    SolveError,
    SolverSettings,
    solve_transition,
)
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory

__all__ = [
    "Catalogue",
    "FeedforwardResult",
    "Limits",
    "SolveError",
    "SolverSettings",
    "Trajectory",
    "Transition",
    "TransitionProblem",
    "load_catalogue",
    "solve_transition",
]
