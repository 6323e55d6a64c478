"""The robust design's rule and its independent measure: the tracking gains of a trajectory
under the rule's weights and the closed-loop tube from `rdip.feedback.sensitivity`, and the
parameter directions the robust NLP follows (rdip.feedforward.robust)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from rdip.feedback.hold import Q_HOLD, R_HOLD, design_hold
from rdip.feedback.sensitivity import TUBE_LEVEL, closed_loop_sensitivity, state_sigma
from rdip.feedback.tracking import Q_TRACK, R_TRACK, discrete_tracking
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory


def _diag(m: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in np.diag(m))


@dataclass(frozen=True)
class RobustRule:
    """The robust design's knobs. Tracking and hold weights are the feedback design's (the
    gains the sensitivity is computed for): q_track, q_hold (7,) diagonals, r scalars, the
    terminal weight = terminal_scale * the hold's discrete Riccati matrix at the end EP.
    w_max, w_path, w_pend [rad^2/s^3 per rad^2]: weights of max sigma_theta^2, mean
    sigma_theta^2 and the end sigma_alpha^2 + sigma_beta^2 at +-`level`. n_dir parameter
    directions; `n_segments` the robust mesh (0: the start's); up to `rounds` NLP solves
    (Riccati: stop when the measured cost falls by less than the fraction `min_gain`).
    `gains`: "frozen" (K of the current trajectory, proximity weight `trust` [rad^2/s^3 per
    mean squared state error], halved on success, x4 on failure) or "riccati" (the DRE in the
    NLP; `exact_hessian` False: L-BFGS). `rho`: proximity weight of the mesh refinement."""

    q_track: tuple[float, ...] = _diag(Q_TRACK)
    r_track: float = float(R_TRACK[0, 0])
    terminal_scale: float = 1.0
    q_hold: tuple[float, ...] = _diag(Q_HOLD)
    r_hold: float = float(R_HOLD[0, 0])
    w_max: float = 3000.0
    w_path: float = 300.0
    w_pend: float = 3000.0
    level: float = TUBE_LEVEL
    n_dir: int = 4
    n_segments: int = 0
    rounds: int = 3
    min_gain: float = 0.05
    rho: float = 1e5
    exact_hessian: bool = True
    gains: str = "riccati"
    trust: float = 1e3
    max_iter: int = 500

    def __post_init__(self) -> None:
        if self.gains not in ("frozen", "riccati"):
            raise ValueError(f"gains: expected 'frozen' or 'riccati', got {self.gains!r}")

    def key(self) -> dict:
        """The rule as plain data, for the cache key."""
        d = dataclasses.asdict(self)
        d["q_track"], d["q_hold"] = list(self.q_track), list(self.q_hold)
        return {"robust": d}


@dataclass(frozen=True)
class TubeFigures:
    """The measured tube of one trajectory under a rule: sigmas [rad] at +-level, the rule's
    penalty (what the robust cost weighs, over all parameters), X (M+1, 7, 19)."""

    max_sigma_theta: float
    end_sigma_theta: float
    end_sigma_alpha: float
    end_sigma_beta: float
    penalty: float
    X: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)

    def as_dict(self) -> dict:
        return {k: round(v, 5) for k, v in dataclasses.asdict(self).items() if k not in ("X", "K")}


def _hold(problem: TransitionProblem, rule: RobustRule):
    return design_hold(
        problem.transition.end, problem.params, np.diag(rule.q_hold), np.array([[rule.r_hold]])
    )


def tracking_gains(traj: Trajectory, problem: TransitionProblem, rule: RobustRule):
    """(K (M, 7), Ad (M, 7, 7), Bd (M, 7)) of the rule's discrete tracking design on traj."""
    _, K, Ad, Bd, _ = discrete_tracking(
        traj,
        problem.params,
        _hold(problem, rule).P_d * rule.terminal_scale,
        Q=np.diag(rule.q_track),
        R=np.array([[rule.r_track]]),
    )
    return K, Ad, Bd


def measure_tube(traj: Trajectory, problem: TransitionProblem, rule: RobustRule) -> TubeFigures:
    """The independent tube of `traj`: gains and sensitivity from `rdip.feedback`."""
    K, Ad, Bd = tracking_gains(traj, problem, rule)
    X = closed_loop_sensitivity(traj, problem.params, K, Ad, Bd)
    sig = state_sigma(X, rule.level)
    var_th = sig[:, 0] ** 2
    penalty = (
        rule.w_max * var_th.max()
        + rule.w_path * var_th.mean()
        + rule.w_pend * (sig[-1, 1] ** 2 + sig[-1, 2] ** 2)
    )
    return TubeFigures(
        float(sig[:, 0].max()),
        float(sig[-1, 0]),
        float(sig[-1, 1]),
        float(sig[-1, 2]),
        float(penalty),
        X,
        K,
    )


def parameter_directions(X: np.ndarray, rule: RobustRule) -> np.ndarray:
    """(19, n_dir) orthonormal parameter directions that carry most of the weighted tube:
    right singular vectors of theta's rows (the worst time, weighted w_max; every 10th
    sample, weighted w_path / count) and the end alpha, beta rows (weighted w_pend)."""
    th = X[:, 0, :]
    k = int(np.argmax(np.linalg.norm(th, axis=1)))
    path = th[::10]
    rows = np.vstack(
        [
            np.sqrt(rule.w_max) * th[k : k + 1],
            np.sqrt(rule.w_path / path.shape[0]) * path,
            np.sqrt(rule.w_pend) * X[-1, 1:3, :],
        ]
    )
    _, _, Vt = np.linalg.svd(rows, full_matrices=False)
    return Vt[: rule.n_dir].T.copy()
