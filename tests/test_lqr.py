"""LQ hold at the equilibria (rdip.feedback.hold) and time-varying LQ tracking (rdip.feedback.tracking).

Checked against SciPy's DARE solver, the stabilising CARE solution from the Hamiltonian's
stable invariant subspace (ordered real Schur form), an independent ZOH (series expansion and
fine-step integration), the LQR return-difference guarantee, the convergence of the
finite-horizon recursions to the algebraic solution, and the O(dt) agreement of the discrete
and continuous TVLQR gains along a real transition.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import schur, solve_discrete_are

from rdip.core.equilibria import equilibria
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import NX, linearize
from rdip.core.params import Params
from rdip.feedback.discretize import zoh
from rdip.feedback.hold import Q_HOLD, R_HOLD, hold_gains, loop_margins
from rdip.feedback.tracking import (
    Q_TRACK,
    R_TRACK,
    continuous_tracking,
    discrete_tracking,
    tracking_gains,
)
from rdip.feedforward.catalogue import load_catalogue
from rdip.feedforward.pipeline import SolverSettings, solve_transition
from rdip.feedforward.problem import TransitionProblem
from rdip.feedforward.trajectory import Trajectory

PARAMS = Params()
EPS = equilibria()
EP_IDS = [ep.name for ep in EPS]


def zoh_series(A: np.ndarray, B: np.ndarray, dt: float, terms: int = 30):
    """A_d = sum (A dt)^k / k!,  B_d = sum A^k dt^(k+1) / (k+1)! B (independent of expm)."""
    n = A.shape[0]
    Ad, Gam = np.zeros((n, n)), np.zeros((n, n))
    term = np.eye(n)  # (A dt)^k / k!
    for k in range(terms):
        Ad += term
        Gam += term * dt / (k + 1)  # A^k dt^(k+1) / (k+1)!
        term = term @ A * dt / (k + 1)
    return Ad, Gam @ B


def zoh_integrated(A: np.ndarray, B: np.ndarray, dt: float):
    """Integrate Phi' = A Phi, Gamma' = A Gamma + B over [0, dt] from (I, 0) with DOP853."""
    n, m = B.shape

    def rhs(_t, z):
        Z = z.reshape(n, n + m)
        dZ = A @ Z
        dZ[:, n:] += B
        return dZ.ravel()

    z0 = np.hstack([np.eye(n), np.zeros((n, m))]).ravel()
    sol = solve_ivp(rhs, (0.0, dt), z0, method="DOP853", rtol=1e-13, atol=1e-15)
    Z = sol.y[:, -1].reshape(n, n + m)
    return Z[:, :n], Z[:, n:]


def constant_trajectory(x: np.ndarray, T: float, n_knots: int = 41) -> Trajectory:
    """A Hermite-Simpson trajectory sitting at state x with u = u_mid = 0 for T seconds."""
    t = np.linspace(0.0, T, n_knots)
    return Trajectory.from_knots(
        "hermite-simpson",
        t,
        np.tile(x, (n_knots, 1)),
        np.zeros(n_knots),
        PARAMS,
        u_mid=np.zeros(n_knots - 1),
    )


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(b).max())


@pytest.fixture(scope="module", params=EPS, ids=EP_IDS)
def hold(request):
    return hold_gains(request.param, PARAMS)


# ---- ZOH --------------------------------------------------------------------------------------


@pytest.mark.parametrize("ep", EPS, ids=EP_IDS)
@pytest.mark.parametrize("dt", [SAMPLE_PERIOD, 0.05])
def test_zoh_matches_series_and_fine_integration(ep, dt):
    A, B = linearize(ep.state, 0.0, PARAMS)
    Ad, Bd = zoh(A, B, dt)
    As, Bs = zoh_series(A, B, dt)
    Ai, Bi = zoh_integrated(A, B, dt)
    np.testing.assert_allclose(Ad, As, rtol=0, atol=1e-12 * max(1.0, np.abs(As).max()))
    np.testing.assert_allclose(Bd, Bs, rtol=0, atol=1e-12 * max(1.0, np.abs(Bs).max()))
    np.testing.assert_allclose(Ad, Ai, rtol=0, atol=1e-10 * max(1.0, np.abs(Ai).max()))
    np.testing.assert_allclose(Bd, Bi, rtol=0, atol=1e-10 * max(1.0, np.abs(Bi).max()))
    # Not just the Euler step: the second-order terms are resolved (matters at dt = 50 ms).
    euler_err = np.abs(Ad - (np.eye(NX) + A * dt)).max()
    assert euler_err > 1e3 * 1e-10 * max(1.0, np.abs(Ai).max())


def test_zoh_batch_equals_zoh_per_system():
    systems = [linearize(ep.state, u, PARAMS) for ep in EPS for u in (0.0, 7.5)]
    A = np.stack([a for a, _ in systems])
    B = np.stack([b for _, b in systems])
    Ad, Bd = zoh(A, B, SAMPLE_PERIOD)
    for i, (a, b) in enumerate(systems):
        ad, bd = zoh(a, b, SAMPLE_PERIOD)
        np.testing.assert_allclose(Ad[i], ad, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(Bd[i], bd, rtol=1e-13, atol=1e-15)


# ---- hold LQR ---------------------------------------------------------------------------------


def test_hold_uses_the_linearisation_at_the_equilibrium(hold):
    A, B = linearize(hold.equilibrium.state, 0.0, PARAMS)
    np.testing.assert_array_equal(hold.A, A)
    np.testing.assert_array_equal(hold.B, B)
    assert hold.K_c.shape == hold.K_d.shape == (1, NX)
    assert hold.dt == SAMPLE_PERIOD


def test_discrete_hold_gain_equals_scipy_dare_on_the_zoh_pair(hold):
    Ad, Bd = zoh_series(hold.A, hold.B, SAMPLE_PERIOD)  # independent discretisation
    Qd, Rd = Q_HOLD * SAMPLE_PERIOD, R_HOLD * SAMPLE_PERIOD
    P = solve_discrete_are(Ad, Bd, Qd, Rd)
    K = np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(hold.P_d, P, rtol=1e-7, atol=1e-9 * np.abs(P).max())
    np.testing.assert_allclose(hold.K_d, K, rtol=1e-7, atol=1e-9 * np.abs(K).max())
    # And the returned P_d satisfies the DARE itself.
    Pd = hold.P_d
    G = Bd.T @ Pd @ Ad
    res = Ad.T @ Pd @ Ad - Pd - G.T @ np.linalg.solve(Rd + Bd.T @ Pd @ Bd, G) + Qd
    assert np.abs(res).max() < 1e-8 * np.abs(Pd).max()


def stabilising_care_solution(A, B, Q, R):
    """The stabilising CARE solution from the Hamiltonian's stable invariant subspace (Laub's
    method with a real Schur form ordered by SciPy's `schur(sort="lhp")`; independent of the
    QZ-based `solve_continuous_are`): H = [[A, -B R^-1 B'], [-Q, -A']], P = U21 U11^-1.
    Returns P and the n stable eigenvalues of H."""
    n = A.shape[0]
    H = np.block([[A, -B @ np.linalg.solve(R, B.T)], [-Q, -A.T]])
    T, U, sdim = schur(H, output="real", sort="lhp")
    assert sdim == n  # no eigenvalue on the imaginary axis: exactly n stable ones
    P = np.linalg.solve(U[:n, :n].T, U[n:, :n].T).T
    return (P + P.T) / 2, np.linalg.eigvals(T[:n, :n])


def test_continuous_hold_riccati_is_the_stabilising_care_solution(hold):
    """P_c solves the CARE A'P + PA - PBR^-1B'P + Q = 0, is symmetric positive definite, equals
    the stabilising solution of the Hamiltonian's stable subspace, and K_c = R^-1 B'P_c places
    the closed loop on exactly the Hamiltonian's stable eigenvalues."""
    A, B, Pc = hold.A, hold.B, hold.P_c
    scale = np.abs(Pc).max()
    res = A.T @ Pc + Pc @ A - Pc @ B @ np.linalg.solve(R_HOLD, B.T @ Pc) + Q_HOLD
    # The residual's terms are as large as |A| |P|: compare with that, not with |P| alone.
    assert np.abs(res).max() < 1e-12 * np.abs(A).max() * scale  # measured <= 3.1e-14
    np.testing.assert_allclose(Pc, Pc.T, rtol=0, atol=1e-12 * scale)
    eig_P = np.linalg.eigvalsh(Pc)
    # (A, Q^1/2) observable: P positive definite (measured lambda_min 0.92 .. 1.39, cond <= 5e4).
    assert eig_P[0] > 1e-6 * eig_P[-1]
    P_ham, stable = stabilising_care_solution(A, B, Q_HOLD, R_HOLD)
    # Measured agreement 2e-14 .. 4.3e-12 of max |P| over the four EPs (EP3 worst).
    np.testing.assert_allclose(Pc, P_ham, rtol=0, atol=1e-10 * scale)
    K_ham = B.T @ P_ham / R_HOLD[0, 0]
    np.testing.assert_allclose(hold.K_c, K_ham, rtol=0, atol=1e-10 * np.abs(K_ham).max())
    poles = np.linalg.eigvals(A - B @ hold.K_c)
    assert poles.real.max() < 0
    np.testing.assert_allclose(
        np.sort_complex(poles), np.sort_complex(stable), rtol=0, atol=1e-10 * np.abs(stable).max()
    )
    # The residual alone does not single out P_c: the anti-stabilising solution -X (X the
    # stabilising solution for -A) solves the same CARE, is negative definite and destabilises.
    P_anti = -stabilising_care_solution(-A, B, Q_HOLD, R_HOLD)[0]
    res_anti = A.T @ P_anti + P_anti @ A - P_anti @ B @ B.T @ P_anti / R_HOLD[0, 0] + Q_HOLD
    assert np.abs(res_anti).max() < 1e-12 * np.abs(A).max() * np.abs(P_anti).max()
    assert np.linalg.eigvalsh(P_anti)[-1] < 0
    assert np.linalg.eigvals(A - B @ B.T @ P_anti / R_HOLD[0, 0]).real.min() > 0


@pytest.mark.parametrize("ep", EPS, ids=EP_IDS)
def test_discrete_hold_converges_to_continuous_at_first_order(ep):
    """The sampled cost Q dt, R dt makes K_d -> K_c as dt -> 0, the gap halving with dt."""
    K_c = hold_gains(ep, PARAMS).K_c
    gaps = [rel(hold_gains(ep, PARAMS, dt=dt).K_d, K_c) for dt in (4e-3, 2e-3, 1e-3)]
    assert gaps[2] < 0.03  # measured 0.83 % (EP2) to 1.7 % (EP0) at 1 ms
    for coarse, fine in itertools.pairwise(gaps):
        assert 1.7 < coarse / fine < 2.3


def test_closed_loop_poles_are_stable(hold):
    poles_c = np.linalg.eigvals(hold.A - hold.B @ hold.K_c)
    Ad, Bd = zoh(hold.A, hold.B, SAMPLE_PERIOD)
    poles_d = np.linalg.eigvals(Ad - Bd @ hold.K_d)
    np.testing.assert_allclose(np.sort_complex(hold.poles_c), np.sort_complex(poles_c), rtol=1e-9)
    np.testing.assert_allclose(np.sort_complex(hold.poles_d), np.sort_complex(poles_d), rtol=1e-9)
    assert hold.poles_c.real.max() < 0
    assert np.abs(hold.poles_d).max() < 1
    # The open loop is not asymptotically stable at any EP (the arm and int_theta are
    # integrators; the upright links are unstable), so stability is the design's doing.
    assert np.linalg.eigvals(hold.A).real.max() > -1e-9


def test_continuous_and_discrete_poles_correspond(hold):
    """z = exp(s dt) to first order in dt: the sampled design has the continuous dynamics."""
    z_from_s = np.exp(hold.poles_c * hold.dt)
    for z in hold.poles_d:
        assert np.abs(z_from_s - z).min() < 5e-4


def test_return_difference_meets_the_lqr_guarantee(hold):
    m = loop_margins(hold)
    assert m["min_return_difference"] >= 1 - 1e-6
    assert m["phase_margin_deg"] >= 60 - 0.05  # |1 + L| >= 1 implies PM >= 60 deg
    assert m["crossover_rad_s"] > 0
    assert math.isclose(
        m["delay_margin_s"], math.radians(m["phase_margin_deg"]) / m["crossover_rad_s"]
    )
    assert m["delay_margin_s"] > 2 * SAMPLE_PERIOD  # a one-sample delay eats little of the margin


def test_return_difference_detects_a_non_optimal_gain(hold):
    """The measure can fail: half the LQR gain has min |1 + L| well below 1 at every EP."""
    weak = dataclasses.replace(hold, K_c=0.5 * hold.K_c)
    assert loop_margins(weak)["min_return_difference"] < 0.9


# ---- finite horizon -> algebraic --------------------------------------------------------------

HORIZON = 20.0
DT_COARSE = 5e-3  # exact for any dt on the discrete side; 4 RK4 substeps of 1.25 ms on the DRE


def _terminal(kind: str) -> np.ndarray:
    if kind == "zero":
        return np.zeros((NX, NX))
    rng = np.random.default_rng(42)
    Qm, _ = np.linalg.qr(rng.normal(size=(NX, NX)))
    return Qm @ np.diag(rng.uniform(0.1, 50.0, NX)) @ Qm.T  # arbitrary SPD


@pytest.mark.parametrize("terminal", ["zero", "random-spd"])
@pytest.mark.parametrize("ep", EPS, ids=EP_IDS)
def test_finite_horizon_recursions_converge_to_the_algebraic_solution(ep, terminal):
    traj = constant_trajectory(ep.state, HORIZON)
    H = _terminal(terminal)
    algebraic = hold_gains(ep, PARAMS, Q=Q_TRACK, R=R_TRACK, dt=DT_COARSE)
    t, K_d, Ad, Bd, eig_d = discrete_tracking(traj, PARAMS, H, dt=DT_COARSE)
    K_c, eig_c = continuous_tracking(traj, PARAMS, H, t)
    M = round(HORIZON / DT_COARSE)
    assert t.shape == (M + 1,) and K_d.shape == (M, NX) and K_c.shape == (M + 1, NX)
    assert Ad.shape == (M, NX, NX) and Bd.shape == (M, NX)
    far = t <= HORIZON - 15.0  # the slowest closed-loop pole is ~ -0.69 1/s
    assert rel(K_d[far[:-1]], algebraic.K_d) < 1e-6
    assert rel(K_c[far], algebraic.K_c) < 1e-6
    assert abs(eig_d[0] / np.linalg.eigvalsh(algebraic.P_d)[-1] - 1) < 1e-6
    assert abs(eig_c[0] / np.linalg.eigvalsh(algebraic.P_c)[-1] - 1) < 1e-6
    # ... while near the end the terminal weight rules: the test could fail.
    assert rel(K_d[-1], algebraic.K_d) > 0.5
    assert rel(K_c[-1], algebraic.K_c) > 0.5
    if terminal == "zero":
        np.testing.assert_array_equal(K_d[-1], 0.0)
        np.testing.assert_array_equal(K_c[-1], 0.0)
    # The constant trajectory's ZOH models are the hold's.
    Ah, Bh = zoh(algebraic.A, algebraic.B, DT_COARSE)
    np.testing.assert_allclose(Ad[0], Ah, atol=1e-12)
    np.testing.assert_allclose(Bd[0], Bh[:, 0], atol=1e-12)


# ---- along a real transition ------------------------------------------------------------------


@pytest.fixture(scope="module")
def swing_up():
    """Transition 11 (EP0 -> EP3, the swing-up) and the hold design at its target."""
    tr = load_catalogue().get(11)
    res = solve_transition(TransitionProblem(tr, PARAMS), SolverSettings(starts=1))
    return tr, res.trajectory


def _gain_gap(traj, tr, dt):
    hd = hold_gains(tr.end, PARAMS, dt=dt)
    t, K_d, _, _, _ = discrete_tracking(traj, PARAMS, hd.P_d, dt)
    K_c, _ = continuous_tracking(traj, PARAMS, hd.P_c, t)
    gap = np.linalg.norm(K_d - K_c[:-1], axis=1) / np.linalg.norm(K_c[:-1], axis=1)
    return gap, K_d, K_c, hd


def test_discrete_and_continuous_tvlqr_agree_to_first_order_in_dt(swing_up):
    tr, traj = swing_up
    gap2, *_ = _gain_gap(traj, tr, 2e-3)
    gap1, K_d, K_c, hd = _gain_gap(traj, tr, 1e-3)
    # Measured at 1 ms: median 1.54 %, 90th percentile 1.8 %, max 6.9 %; at 2 ms twice that.
    assert np.median(gap1) < 0.03
    assert np.percentile(gap1, 90) < 0.05
    assert gap1.max() < 0.15
    ratio = np.median(gap2) / np.median(gap1)
    assert 1.7 < ratio < 2.3  # measured 1.98
    # The gains really vary along the swing-up (else the comparison says little).
    assert np.ptp(K_c, axis=0).max() > 0.5 * np.abs(K_c).max()
    # Smooth hand-over: at the end both meet the hold gains at the target EP.
    assert rel(K_c[-1], hd.K_c[0]) < 1e-9  # P(T) = P_c, B(T) is B at the EP
    assert rel(K_d[-1], hd.K_d[0]) < 1e-6  # measured 5.6e-9 (midpoint 0.5 ms before T)


def test_rk4_riccati_agrees_with_dop853(swing_up):
    tr, traj = swing_up
    hd = hold_gains(tr.end, PARAMS)
    t = np.minimum(np.arange(round(traj.T / SAMPLE_PERIOD) + 1) * SAMPLE_PERIOD, traj.T)
    K_rk4, eig_rk4 = continuous_tracking(traj, PARAMS, hd.P_c, t, method="rk4")
    K_ref, eig_ref = continuous_tracking(traj, PARAMS, hd.P_c, t, method="dop853", rtol=1e-10)
    assert rel(K_rk4, K_ref) < 1e-6  # measured 1.3e-8
    assert rel(eig_rk4, eig_ref) < 1e-6
    # One RK4 step per sample is visibly coarser than the default four (the check can fail).
    K_one, _ = continuous_tracking(traj, PARAMS, hd.P_c, t, substeps=1)
    assert rel(K_one, K_ref) > 3 * rel(K_rk4, K_ref)


def test_design_tracking_bundles_both_designs(swing_up):
    tr, traj = swing_up
    hd = hold_gains(tr.end, PARAMS)
    d = tracking_gains(traj, PARAMS, hd.P_c, hd.P_d)
    t, K_d, Ad, Bd, eig_d = discrete_tracking(traj, PARAMS, hd.P_d)
    K_c, eig_c = continuous_tracking(traj, PARAMS, hd.P_c, t)
    np.testing.assert_array_equal(d.t, t)
    np.testing.assert_array_equal(d.K_d, K_d)
    np.testing.assert_array_equal(d.Ad, Ad)
    np.testing.assert_array_equal(d.Bd, Bd)
    np.testing.assert_array_equal(d.P_d_max_eig, eig_d)
    np.testing.assert_array_equal(d.K_c, K_c)
    np.testing.assert_array_equal(d.P_c_max_eig, eig_c)
    assert d.t[0] == 0.0 and d.t[-1] == traj.T and d.K_d.shape == (d.t.size - 1, NX)
    sp = d.spikes()
    kd = np.abs(K_d).max(axis=1)
    assert sp["max_abs_K_d"] == kd.max()
    assert sp["t_max_abs_K_d"] == t[kd.argmax()]
    assert sp["max_eig_P_d"] == eig_d.max()
    assert sp["max_abs_K_c"] == np.abs(K_c).max()
    d_only = tracking_gains(traj, PARAMS, hd.P_c, hd.P_d, continuous=False)
    assert d_only.K_c is None and d_only.P_c_max_eig is None
    assert "max_abs_K_c" not in d_only.spikes()
