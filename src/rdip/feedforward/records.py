"""The small records the feedforward pipeline passes around: one NLP solve's entry in the log,
a coarse candidate with where it came from, and a verified (or not yet) refinement step."""

from __future__ import annotations

from dataclasses import dataclass

from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import CollocationSolution
from rdip.feedforward.verify import Verification


@dataclass(frozen=True)
class Attempt:
    """One NLP solve of the pipeline, for the log and the sidecar. `cost`: the objective of
    the problem solved; `energy`: its integral of u^2 [rad^2/s^3]."""

    stage: str
    guess: str
    transcription: str
    n_segments: int
    status: str
    cost: float
    energy: float
    iterations: int
    solve_time: float
    active: tuple[str, ...] = ()
    verified: bool | None = None
    note: str = ""

    @classmethod
    def of(
        cls,
        stage: str,
        guess: str,
        sol: CollocationSolution,
        verified: bool | None = None,
        note: str = "",
    ) -> Attempt:
        return cls(
            stage,
            guess,
            sol.transcription,
            sol.n_segments,
            sol.status,
            sol.cost,
            sol.energy,
            sol.iterations,
            sol.solve_time,
            sol.active,
            verified,
            note,
        )

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["active"] = list(self.active)
        return d


@dataclass(frozen=True)
class Candidate:
    """A converged solve and a label of where it came from (guess, transcription, rescue)."""

    solution: CollocationSolution
    origin: str


@dataclass(frozen=True)
class RefineStep:
    """One refinement solve on a finer mesh: the knot trajectory, its samples at the control
    rate and the independent verification of both."""

    solution: CollocationSolution
    trajectory: Trajectory
    sampled: Trajectory
    verification: Verification
    origin: str
