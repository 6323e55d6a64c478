"""The reduced models of rdip.identify come from the one model definition; the simulator and its
sensitivities are checked against rdip.core.integrate and finite differences."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rdip.core.integrate import simulate_linear_input
from rdip.core.model import COULOMB_RATE, NP, pendulum_terms
from rdip.core.params import Params
from rdip.identify.reduced import (
    DOUBLE,
    PENDULUM2_FIELDS,
    SINGLE,
    single_pendulum_coefficients,
    single_pendulum_dynamics,
    single_pendulum_terms,
    without_pendulum2,
)
from rdip.identify.simulate import Rollout, simulate
from rdip.identify.synthetic import pendulum2_removed

IDX = {n: i for i, n in enumerate(Params.names())}


def _raw_vector_without_pendulum2(rng: np.random.Generator) -> np.ndarray:
    """A random physical-looking parameter vector with M2 = 0 and pendulum 2's inertias and
    friction 0, pendulum 1 with Coulomb friction (not a valid Params: it bypasses validation on
    purpose)."""
    p = Params().vector() * rng.uniform(0.7, 1.3, len(Params.names()))
    p[IDX["g"]] = 9.81
    p[IDX["fc1"]] = rng.uniform(1e-6, 1e-3)
    for n in PENDULUM2_FIELDS:
        p[IDX[n]] = 0.0
    return p


def test_massless_pendulum2_decouples_alpha_equation_from_beta():
    """pendulum_terms (the double model) with pendulum 2 massless: the alpha row has no
    coupling to beta_ddot and does not depend on beta or beta_dot, and it equals the single
    model's equation."""
    rng = np.random.default_rng(11)
    fn = ca.Function(
        "pt", [x := ca.SX.sym("x", 7), p := ca.SX.sym("p", NP)], [*pendulum_terms(x, p)]
    )
    xs, ps = ca.SX.sym("xs", 4), ca.SX.sym("ps", NP)
    single = ca.Function("st", [xs, ps], [*single_pendulum_terms(xs, ps)])
    for _ in range(5):
        p = _raw_vector_without_pendulum2(rng)
        th, a, b, thd, ad, bd = rng.uniform(-3, 3, 6)
        M, n, d = (np.asarray(v) for v in fn([th, a, b, thd, ad, bd, 0.0], p))
        M_b, n_b, d_b = (np.asarray(v) for v in fn([th, a, b + 1.0, thd, ad, bd - 2.0, 0.0], p))
        assert M[0, 1] == 0.0
        np.testing.assert_allclose([M[0, 0], n[0, 0], d[0, 0]], [M_b[0, 0], n_b[0, 0], d_b[0, 0]])
        m_s, n_s, d_s = (float(v) for v in single([th, a, thd, ad], p))
        np.testing.assert_allclose([m_s, n_s, d_s], [M[0, 0], n[0, 0], d[0, 0]], rtol=1e-14)


def test_single_model_is_the_papers_eq3_plus_the_rotary_terms():
    """alpha_ddot = z1 sin a - z2 ad - b cos(a) u + (k/2) thd^2 sin 2a - z3 tanh(ad / w_eps)
    with the paper's eq. 4 z1 = m g l / (Ixx + m l^2), z2 = c / (Ixx + m l^2), written here by
    hand from Table-1 symbols; b = (m l r1 - Ixz1) / (Ixx + m l^2) and k = (m l^2 + Iyy - Izz) /
    (Ixx + m l^2) are the rotary rig's input gain and centrifugal term (the cart form has
    b = z1/g, k = 0); z3 = fc / (Ixx + m l^2) the Coulomb friction's deceleration."""
    rng = np.random.default_rng(12)
    xs, u, ps = ca.SX.sym("xs", 4), ca.SX.sym("u"), ca.SX.sym("p", NP)
    f = ca.Function("f", [xs, u, ps], [single_pendulum_dynamics(xs, u, ps)])
    for _ in range(5):
        p = _raw_vector_without_pendulum2(rng)
        m, l, ixx, c = p[IDX["M1"]], p[IDX["l1"]], p[IDX["Ixx1"]], p[IDX["c1"]]
        J = ixx + m * l**2
        z1, z2, z3 = m * 9.81 * l / J, c / J, p[IDX["fc1"]] / J
        b = (m * l * p[IDX["r1"]] - p[IDX["Ixz1"]]) / J
        k = (m * l**2 + p[IDX["Iyy1"]] - p[IDX["Izz1"]]) / J
        th, a, thd, ad, uu = rng.uniform(-3, 3, 5)
        out = np.asarray(f([th, a, thd, ad], uu, p)).ravel()
        expect = z1 * np.sin(a) - z2 * ad - b * np.cos(a) * uu + k / 2 * thd**2 * np.sin(2 * a)
        expect -= z3 * np.tanh(ad / COULOMB_RATE)
        np.testing.assert_allclose(out, [thd, ad, uu, expect], rtol=1e-12, atol=1e-12)
        coef = single_pendulum_coefficients(p)
        np.testing.assert_allclose([coef[k_] for k_ in ("z1", "z2", "b", "k")], [z1, z2, b, k])


def test_without_pendulum2_zeroes_exactly_the_pendulum2_fields():
    p = Params().replace(fc1=1e-5, fc2=5e-6).vector()
    q = without_pendulum2(p)
    changed = {n for n in Params.names() if q[IDX[n]] != p[IDX[n]]}
    assert changed == set(PENDULUM2_FIELDS)


def test_double_rollout_matches_rdip_integrate():
    """The estimator's simulator is the package's integrator (same RK4, same linear input)."""
    rng = np.random.default_rng(3)
    t = np.arange(801) * 1e-3
    u = 5 * np.sin(7 * t) + rng.normal(0, 1, t.size)
    x0 = np.array([0.1, -np.pi + 0.3, 0.2, 0.5, -0.4, 0.3, 0.0])
    ours = simulate(DOUBLE, x0, t, u[:-1], u[1:], Params().vector(), substeps=2)
    ref = simulate_linear_input(x0, t, u, Params(), substeps=2)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-11)


def test_single_model_matches_double_with_pendulum2_removed():
    """SINGLE against the full model integrated with pendulum 2 scaled to 1e-9 of its mass."""
    t = np.arange(3001) * 1e-3
    u = 8 * np.sin(5 * t)
    params = pendulum2_removed(Params())
    xd = simulate(DOUBLE, [0, -np.pi + 0.5, 0.1, 0, 0.2, 0, 0], t, u[:-1], p=params.vector())
    xs = simulate(SINGLE, [0, -np.pi + 0.5, 0, 0.2], t, u[:-1], p=Params().vector())
    np.testing.assert_allclose(xs[:, 1], xd[:, 1], atol=1e-8)
    assert np.ptp(xs[:, 1]) > 0.5


@pytest.mark.parametrize("model", [SINGLE, DOUBLE], ids=lambda m: m.name)
def test_sensitivities_match_finite_differences(model):
    rng = np.random.default_rng(5)
    free = (IDX["Ixx1"], IDX["c1"]) if model is SINGLE else (IDX["Ixx2"], IDX["c2"])
    states = model.angle_index + model.rate_index
    roll = Rollout(model, free, states)
    p = Params().vector()
    scale = np.ones_like(p)
    scale[list(free)] = p[list(free)]
    x0 = model.initial_state(0.0, 0.3, -np.pi + rng.uniform(0.2, 0.5, len(model.outputs)), 0.1)
    z = np.concatenate([[1.05, 0.9], x0[list(states)]])
    t = np.arange(1501) * 1e-3
    u = 6 * np.sin(4 * t[:-1])
    _, S = roll.run(z, p, scale, x0, t, u)
    for j in range(z.size):
        h = 1e-4 * max(1.0, abs(z[j]))
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        Xp, _ = roll.run(zp, p, scale, x0, t, u)
        Xm, _ = roll.run(zm, p, scale, x0, t, u)
        fd = (Xp - Xm) / (2 * h)
        np.testing.assert_allclose(S[:, :, j], fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())
