"""The hold gain made robust to parameter errors (rdip.feedback.robust_hold): its linear loop
is the controller's, it predicts which rigs the flown hold loses, and the robust gain keeps
every sampled rig and unseen ones stable without slowing the nominal hold."""

from __future__ import annotations

import numpy as np
import pytest

from rdip.core.equilibria import equilibria
from rdip.core.model import linearize
from rdip.core.params import Params
from rdip.design import load_design
from rdip.design.apply import design_holds
from rdip.experiment.loop import run_experiment
from rdip.feedback.controller import TransitionController
from rdip.feedback.discretize import zoh
from rdip.feedback.robust_hold import (
    DECAY,
    controller_rows,
    hold_loops,
    rig_step,
    robust_hold_gain,
    sampled_rigs,
    slowest_decay,
    with_gain,
)
from rdip.feedback.schedule import (
    W_RATES,
    hold_filter,
    hold_schedule,
    measurement_noise,
    process_noise,
)
from rdip.rig.kinds import make_plant
from rdip.rig.plant import get_profile

PARAMS = Params()
DESIGN = load_design("adaptive")
DT, LAG = 1e-3, 0.003
U_MAX, THETA_MAX = 120.0, 1.5


@pytest.fixture(scope="module")
def ep3():
    hold = design_holds(DESIGN, PARAMS)["EP3"]
    V = measurement_noise(True)
    W = process_noise(DESIGN.estimator.rate_noise)
    Ad, Bd, L = hold_filter(hold, V, W)
    return hold, Ad, Bd[:, 0], L


def _sigma(hold, Ad, Bd, L, rigs, K):
    x = hold.equilibrium.state[:7]
    steps = [rig_step(*linearize(x, 0.0, p), LAG, DT) for p in rigs]
    return slowest_decay(with_gain(hold_loops(steps, Ad, Bd, L), controller_rows(Ad, Bd, L), K), DT)


def test_without_lag_the_rig_step_is_the_zero_order_hold_of_the_model():
    ep = equilibria(2)[3]
    A, B = linearize(ep.state[:7], 0.0, PARAMS)
    F, G = rig_step(A, B, 0.0, DT)
    Ad, Bd = zoh(A[:6, :6], B[:6], DT)
    np.testing.assert_allclose(F[:6, :6], Ad, atol=1e-15)
    np.testing.assert_allclose(G[:6], Bd[:, 0], atol=1e-15)
    assert np.all(F[6] == 0) and G[6] == 1.0
    # With a lag the delivered acceleration relaxes to the command: a step of 1 over one
    # sample gives 1 - exp(-dt / lag).
    F, G = rig_step(A, B, LAG, DT)
    assert G[6] == pytest.approx(1 - np.exp(-DT / LAG), rel=1e-12)


def test_the_linear_loop_predicts_which_rigs_the_flown_hold_loses(ep3):
    """Rigs drawn within +-12 %: the ones whose linear loop (LQR gain) is unstable fall in the
    nonlinear closed loop of the simulated rig (quantised encoders, delay, lag, saturation),
    the ones with a margin hold."""
    hold, Ad, Bd, L = ep3
    rigs = sampled_rigs(PARAMS, 0.12, n=120, seed=9090)
    sig = _sigma(hold, Ad, Bd, L, rigs, hold.K_d)
    unstable = [i for i in np.argsort(-sig)[:2] if sig[i] > 0.5]
    stable = [i for i in np.argsort(sig)[:2]]
    assert len(unstable) == 2, f"no clearly unstable rig among 120 (largest sigma {sig.max()})"
    profile = get_profile("rig")
    x0 = hold.equilibrium.state[:7].copy()
    x0[1] += 0.02  # exactly upright and at rest, the joints' Coulomb friction holds it there
    for i, lost in [(i, True) for i in unstable] + [(i, False) for i in stable]:
        schedule = hold_schedule(
            hold, 4.0, U_MAX, THETA_MAX, rate_noise=DESIGN.estimator.rate_noise
        )
        rng = np.random.default_rng([9090, int(i)])
        plant = make_plant("builtin", rigs[i], profile, x0, rng)
        log = run_experiment(schedule, plant, TransitionController(schedule, 1), profile)
        assert (log.fault_reason is not None) == lost, (i, sig[i], log.fault_reason)


def test_the_robust_gain_keeps_sampled_and_unseen_rigs_stable_at_the_nominal_speed(ep3):
    hold, Ad, Bd, L = ep3
    x = hold.equilibrium.state[:7]
    r = robust_hold_gain(x, hold.K_d, Ad, Bd, L, PARAMS, 0.12, LAG, DT)
    # The LQR gain loses ~4 % of the sampled rigs, the robust one a quarter of that or less
    # (at +-12 % a few rigs stay out of reach without slowing the nominal hold).
    assert r.unstable_before > 0.02 and r.unstable_after <= r.unstable_before / 4
    np.testing.assert_allclose(r.K, hold.K_d * r.scale, rtol=1e-12)
    # The nominal hold is not slowed (the design's NOMINAL_SHARE, within the penalty's give).
    nominal = _sigma(hold, Ad, Bd, L, [PARAMS], r.K)[0]
    lqr = _sigma(hold, Ad, Bd, L, [PARAMS], hold.K_d)[0]
    assert nominal < 0.9 * lqr < 0
    # Rigs it was not made on (another seed): at +-10 % the LQR gain loses some, it none.
    unseen = sampled_rigs(PARAMS, 0.10, n=300, seed=7070)
    assert np.mean(_sigma(hold, Ad, Bd, L, unseen, hold.K_d) > 0) > 0.003
    assert np.all(_sigma(hold, Ad, Bd, L, unseen, r.K) < 0)
    # Remembered: the same question gets the same object.
    assert robust_hold_gain(x, hold.K_d, Ad, Bd, L, PARAMS, 0.12, LAG, DT) is r


def test_where_the_lqr_gain_is_robust_it_is_kept():
    """EP1's hold keeps every rig within +-5 % decaying faster than DECAY: nothing changes."""
    hold = design_holds(DESIGN, PARAMS)["EP1"]
    Ad, Bd, L = hold_filter(hold, measurement_noise(True), process_noise(W_RATES))
    x = hold.equilibrium.state[:7]
    r = robust_hold_gain(x, hold.K_d, Ad, Bd[:, 0], L, PARAMS, 0.05, LAG, DT)
    assert r.slow_before == 0.0 and np.all(r.scale == 1.0)
    np.testing.assert_array_equal(r.K, hold.K_d)
    assert np.all(_sigma(hold, Ad, Bd[:, 0], L, sampled_rigs(PARAMS, 0.05, n=50), r.K) < -DECAY)
