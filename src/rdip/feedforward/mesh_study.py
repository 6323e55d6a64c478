"""Cost and accuracy of one transition against the mesh size N (docs/reference/feedforward.md).

Each row is one solve from the straight-line guess on a uniform mesh, with the figures of the
independent verification: the largest knot-interval angle error, the largest collocation error
and the largest 10 ms window error of the 1 kHz samples.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from rdip.core.hardware import SAMPLE_RATE
from rdip.feedforward.guesses import straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import get_transcription
from rdip.feedforward.verify import (
    Tolerances,
    collocation_errors,
    knot_interval_errors,
    window_error,
)


@dataclass(frozen=True)
class MeshStudyRow:
    """One solve. Errors are None when the solver failed. energy [rad^2/s^3]; errors [rad]
    (collocation error: integral of the residual, per state unit times s)."""

    transcription: str
    n_segments: int
    status: str
    iterations: int
    solve_time: float
    energy: float | None
    dynamics_error: float | None
    collocation_error: float | None
    window_error: float | None

    def markdown(self) -> str:
        if self.energy is None:
            figs = "- | - | - | -"
        else:
            figs = (
                f"{self.energy:.3f} | {self.dynamics_error:.2e} | "
                f"{self.collocation_error:.2e} | {self.window_error:.2e}"
            )
        return (
            f"| {self.transcription} | {self.n_segments} | {self.status} | {self.iterations} | "
            f"{self.solve_time:.2f} | {figs} |"
        )


MARKDOWN_HEADER = (
    "| transcription | N | status | iterations | solve time [s] | J | max knot-interval "
    "angle error [rad] | max collocation error | max 10 ms window error [rad] |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def mesh_study(
    problem: TransitionProblem,
    sizes: Iterable[int],
    transcriptions: Iterable[str],
    progress: Callable[[MeshStudyRow], None] = lambda _row: None,
) -> list[MeshStudyRow]:
    """Solve `problem` on every mesh size with every transcription; rows in that order."""
    window = Tolerances().window
    rows = []
    for name in transcriptions:
        tc = get_transcription(name)
        for n in sizes:
            sol = tc.solve(problem, n, straight_line(problem, tc, n))
            figs = (None, None, None, None)
            if sol.success:
                traj = Trajectory.from_solution(sol, problem.params)
                figs = (
                    sol.energy,
                    float(knot_interval_errors(traj, problem)[:, :3].max()),
                    float(collocation_errors(traj, problem).max()),
                    window_error(traj.sample(SAMPLE_RATE, problem.params), problem, window),
                )
            row = MeshStudyRow(name, n, sol.status, sol.iterations, sol.solve_time, *figs)
            progress(row)
            rows.append(row)
    return rows
