"""Robust feedforward (rdip.feedforward.robust): the augmented sensitivity equations are the
continuous counterpart of rdip.feedback.sensitivity; the robust solve verifies, keeps the
transition's boundary conditions and limits, shrinks the measured tube and costs energy."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.integrate import rk4
from rdip.core.model import NX
from rdip.core.params import Params
from rdip.feedback.sensitivity import closed_loop_sensitivity
from rdip.feedback.tracking import continuous_tracking
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.guesses import straight_line
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.robust_nlp import NPT, augmented_dynamics, riccati_guess
from rdip.feedforward.robust_rule import (
    RobustRule,
    _hold,
    measure_tube,
    parameter_directions,
    tracking_gains,
)
from rdip.feedforward.trajectory import Trajectory
from rdip.feedforward.transcription import get_transcription


@pytest.fixture(scope="module")
def case():
    """Transition 11 (EP0 -> EP3), energy-optimal on a Hermite-Simpson mesh of 120."""
    tr = {t.number: t for t in load_catalogue()}[11]
    problem = TransitionProblem(tr, Params())
    hs = get_transcription("hermite-simpson")
    trap = get_transcription("trapezoidal")
    coarse = trap.solve(problem, 50, straight_line(problem, trap, 50), max_iter=1000)
    assert coarse.success
    from rdip.feedforward.guesses import resampled

    guess = resampled(Trajectory.from_solution(coarse, problem.params), hs, 120, problem.T)
    sol = hs.solve(problem, 120, guess, max_iter=1000)
    assert sol.success
    return problem, Trajectory.from_solution(sol, problem.params)


def test_riccati_guess_gives_the_tracking_gains(case):
    """The DRE of the augmented dynamics, integrated backwards, reproduces the continuous
    tracking gains of rdip.feedback.tracking (the one design the controller uses)."""
    problem, traj = case
    rule = RobustRule()
    t = np.linspace(0.0, problem.T, 101)
    H = _hold(problem, rule).P_c
    q = np.asarray(rule.q_track)
    Pt = riccati_guess(traj, problem.params, t, H, np.ones(NX), q, rule.r_track, problem.f, 4)
    fa = augmented_dynamics(problem.f, 0)
    pv = problem.params.vector()
    K = np.array(
        [
            np.asarray(
                fa(
                    np.concatenate([traj.state([ti])[0], Pt[i]]),
                    traj.input([ti])[0],
                    pv,
                    np.zeros(0),
                    np.ones(NX),
                    q,
                    rule.r_track,
                )[1]
            ).ravel()
            for i, ti in enumerate(t)
        ]
    )
    grid = np.minimum(
        np.arange(int(round(problem.T / SAMPLE_PERIOD)) + 1) * SAMPLE_PERIOD, problem.T
    )
    Kc, _ = continuous_tracking(traj, problem.params, H, grid, np.diag(q), np.array([[1.0]]))
    Kc = np.column_stack([np.interp(t, grid, Kc[:, i]) for i in range(NX)])
    scale = np.abs(Kc).max(axis=0)
    assert np.max(np.abs(K - Kc) / scale) < 2e-3


def test_augmented_sensitivities_match_the_discrete_propagation(case):
    """S_d' = (A - B K) S_d + F diag(p) v_d integrated along the trajectory with its own
    continuous gains agrees with closed_loop_sensitivity (discrete gains, 1 kHz ZOH) to the
    difference of the two designs, O(dt): a few per cent of the peak."""
    problem, traj = case
    rule = RobustRule(n_dir=3)
    fig = measure_tube(traj, problem, rule)
    V = parameter_directions(fig.X, rule)
    K, Ad, Bd = tracking_gains(traj, problem, rule)
    X = closed_loop_sensitivity(traj, problem.params, K, Ad, Bd)
    np.testing.assert_allclose(X, fig.X)  # measure_tube is closed_loop_sensitivity
    # Integrate the augmented system forward on the 1 kHz grid: x, S from the model; P from
    # the backward DRE (sampled), which the forward pass only reads.
    M = K.shape[0]
    grid = np.minimum(np.arange(M + 1) * SAMPLE_PERIOD, problem.T)
    H = _hold(problem, rule).P_c
    q = np.asarray(rule.q_track)
    Pt = riccati_guess(traj, problem.params, grid, H, np.ones(NX), q, rule.r_track, problem.f, 4)
    fa = augmented_dynamics(problem.f, V.shape[1])
    pv = problem.params.vector()
    C = (pv[:, None] * V).T.ravel()
    S = np.zeros(NX * V.shape[1])
    out = [S.copy()]
    for k in range(M):

        def rhs(S, s, k=k):
            tk = grid[k] + s * (grid[k + 1] - grid[k])
            P = Pt[k] + s * (Pt[k + 1] - Pt[k])
            xa = np.concatenate([traj.state([tk])[0], P, S])
            return np.asarray(
                fa(xa, traj.input([tk])[0], pv, C, np.ones(NX), q, rule.r_track)[0]
            ).ravel()[NX + NPT :]

        S = rk4(rhs, S, grid[k + 1] - grid[k])
        out.append(S.copy())
    S = np.array(out).reshape(M + 1, V.shape[1], NX)
    ref = np.einsum("kip,pd->kdi", X, V)
    for d in range(V.shape[1]):
        peak = np.abs(ref[:, d, 0]).max()
        assert np.abs(S[:, d, 0] - ref[:, d, 0]).max() < 0.05 * peak
        assert np.abs(S[-1, d, 1:3] - ref[-1, d, 1:3]).max() < 0.05 * np.abs(ref[:, d, 1:3]).max()


def test_rule_is_picklable_and_keyed():
    rule = RobustRule(w_max=100.0)
    assert pickle.loads(pickle.dumps(rule)) == rule
    key = rule.key()["robust"]
    assert key["w_max"] == 100.0 and len(key["q_track"]) == NX


@pytest.fixture(scope="module")
def verified_start():
    """Transition 11's verified energy-optimal solution from the pipeline."""
    from rdip.feedforward.pipeline import SolverSettings, solve_transition

    tr = {t.number: t for t in load_catalogue()}[11]
    problem = TransitionProblem(tr, Params())
    settings = SolverSettings(starts=1, refine_top=1)
    return problem, settings, solve_transition(problem, settings)


@pytest.mark.slow
def test_frozen_gains_fall_back_to_the_verified_start(verified_start):
    """With frozen gains the NLP's predicted tube is not the measured one (the gains
    re-designed on the new trajectory undo the gain): on transition 11 no step lowers the
    measured robust cost, and the verified start comes back with `kept` saying why."""
    from rdip.feedforward.robust import robust_solve

    problem, settings, start = verified_start
    res = robust_solve(problem, start, RobustRule(n_dir=2, rounds=3, gains="frozen"), settings)
    assert res.kept.startswith("robust solve not kept"), res.kept
    assert res.trajectory is start.trajectory and res.verification.passed
    assert len(res.attempts) == len(start.attempts) + 3
