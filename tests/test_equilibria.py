"""Equilibria: binary naming (docs/reference/model.md#equilibria), fixed points, linearisation, stability and
controllability, equivalence modulo 2 pi."""

from __future__ import annotations

import numpy as np
import pytest

import rdip
from rdip import Params
from rdip.core.equilibria import (
    analyse_equilibrium,
    controllability_matrix,
    equilibria,
    equilibrium_by_name,
    equivalent_equilibrium,
    wrap_angle,
)

PI = np.pi
SPEC_TABLE = {  # the paper's equilibria (docs/reference/model.md)
    "EP0": ("Down-Down", (0.0, -PI, 0.0)),
    "EP1": ("Down-Up", (0.0, -PI, -PI)),
    "EP2": ("Up-Down", (0.0, 0.0, -PI)),
    "EP3": ("Up-Up", (0.0, 0.0, 0.0)),
}


def perturbed_params(rng: np.random.Generator, spread: float = 0.2) -> Params:
    """Every field scaled by a random factor in [1 - spread, 1 + spread], redrawn until the
    inertia tensors are physical (pendulum 1's triangle inequality has little margin)."""
    base = Params().as_dict()
    for _ in range(1000):
        draw = {n: v * (1 + rng.uniform(-spread, spread)) for n, v in base.items()}
        try:
            return Params(**draw)
        except rdip.ParamsError:
            continue
    raise AssertionError("no valid perturbed parameter set found")


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    x = np.empty((n, 7))
    x[:, 0:3] = rng.uniform(-2 * PI, 2 * PI, (n, 3))
    x[:, 3:6] = rng.uniform(-10.0, 10.0, (n, 3))
    x[:, 6] = rng.uniform(-1.0, 1.0, n)
    return x


def fd_jacobians(x: np.ndarray, u: float, params: Params, h: float = 1e-6):
    A = np.empty((7, 7))
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        A[:, j] = (rdip.dynamics(x + e, u, params) - rdip.dynamics(x - e, u, params)) / (2 * h)
    B = (rdip.dynamics(x, u + h, params) - rdip.dynamics(x, u - h, params)) / (2 * h)
    return A, B[:, None]


# ---- naming ---------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_count_and_unique_binary_names(n):
    eps = equilibria(n)
    assert len(eps) == 2**n
    assert [ep.name for ep in eps] == [f"EP{i}" for i in range(2**n)]
    assert len({ep.label for ep in eps}) == 2**n
    assert len({ep.ups for ep in eps}) == 2**n
    for ep in eps:
        # Bits name the links first to last, most significant first, Up = 1.
        assert int("".join("1" if up else "0" for up in ep.ups), 2) == ep.index
        assert len(ep.ups) == n
        assert ep.state.shape == (2 * n + 3,)
        np.testing.assert_array_equal(ep.state[n + 1 :], 0.0)  # rates and int_theta
        assert ep.state[0] == 0.0
        assert ep.label == "-".join("Up" if up else "Down" for up in ep.ups)


def test_two_links_match_spec_table():
    eps = equilibria(2)
    for a, b in zip(equilibria(), eps, strict=True):  # the default is two links
        assert a.name == b.name and np.array_equal(a.state, b.state)
    assert [ep.name for ep in eps] == list(SPEC_TABLE)
    for ep in eps:
        label, angles = SPEC_TABLE[ep.name]
        assert ep.label == label
        np.testing.assert_array_equal(ep.angles, angles)
        np.testing.assert_array_equal(ep.state, [*angles, 0, 0, 0, 0])


def test_three_links_absolute_angles():
    for ep in equilibria(3):
        absolute = np.cumsum(ep.angles[1:])
        expected = np.where(ep.ups, 0.0, -PI)
        np.testing.assert_allclose(wrap_angle(absolute - expected), 0.0, atol=1e-12)
        # Relative angles are stored wrapped into [-pi, pi).
        assert np.all(ep.angles[1:] >= -PI) and np.all(ep.angles[1:] < PI)
    # Down-Up-Down: absolute (-pi, 0, -pi), relative (-pi, pi, -pi) wrapped to (-pi, -pi, -pi).
    np.testing.assert_array_equal(equilibria(3)[0b010].angles, [0, -PI, -PI, -PI])
    np.testing.assert_array_equal(equilibria(3)[0b111].angles, [0, 0, 0, 0])


def test_equilibria_compare_equal():
    assert equilibria(2)[3] == equilibria(2)[3]
    assert equilibria(2)[1] != equilibria(2)[2]


def test_invalid_link_count():
    with pytest.raises(ValueError, match="n_links"):
        equilibria(0)


def test_equilibrium_by_name():
    assert equilibrium_by_name("EP2").label == "Up-Down"
    assert equilibrium_by_name(" ep1 ").label == "Down-Up"
    assert equilibrium_by_name("EP7", n_links=3).label == "Up-Up-Up"
    with pytest.raises(KeyError, match="EP4"):
        equilibrium_by_name("EP4")


# ---- fixed points ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [None, 0, 1, 2])
def test_every_ep_is_a_fixed_point(seed):
    params = Params() if seed is None else perturbed_params(np.random.default_rng(seed))
    for ep in equilibria(2):
        xdot = rdip.dynamics(ep.state, 0.0, params)
        assert xdot.shape == (7,)
        assert np.max(np.abs(xdot)) < 1e-13, (ep.name, xdot)
        # Shifted by full turns it is the same physical point.
        shifted = ep.state + 2 * PI * np.array([1, -2, 3, 0, 0, 0, 0])
        assert np.max(np.abs(rdip.dynamics(shifted, 0.0, params)[:6])) < 1e-12


def test_non_equilibria_are_not_fixed_points():
    # Guards the test above: the model does move away from a tilted or driven state.
    for ep in equilibria(2):
        tilted = ep.state + np.array([0, 0.1, 0, 0, 0, 0, 0])
        assert np.max(np.abs(rdip.dynamics(tilted, 0.0)[3:6])) > 0.1
        assert abs(rdip.dynamics(ep.state, 1.0)[3]) == 1.0


def test_perturbed_params_differ():
    p = perturbed_params(np.random.default_rng(0))
    base = Params().vector()
    drawn = base != 0  # the Coulomb frictions of the paper's rig are 0: scaled, they stay 0
    rel = np.abs(p.vector()[drawn] / base[drawn] - 1)
    assert np.all(rel > 0) and np.all(rel <= 0.2)
    assert np.all(p.vector()[~drawn] == 0)


# ---- linearisation --------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [10, 11])
def test_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    params = Params() if seed == 10 else perturbed_params(rng)
    for x in random_states(rng, 8):
        u = float(rng.uniform(-50, 50))
        A, B = rdip.linearize(x, u, params)
        assert A.shape == (7, 7) and B.shape == (7, 1)
        A_fd, B_fd = fd_jacobians(x, u, params)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-6 * np.abs(B).max())
        # The kinematic rows are exact.
        np.testing.assert_array_equal(A[0:3, 3:6], np.eye(3))
        assert A[6, 0] == 1.0 and B[3, 0] == 1.0


def test_jacobians_at_equilibria_match_finite_differences():
    for ep in equilibria(2):
        A, B = rdip.linearize(ep.state, 0.0)
        A_fd, B_fd = fd_jacobians(ep.state, 0.0, Params())
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_batched_linearize_equals_single():
    rng = np.random.default_rng(3)
    X = random_states(rng, 6)
    U = rng.uniform(-50, 50, 6)
    A, B = rdip.linearize(X, U)
    assert A.shape == (6, 7, 7) and B.shape == (6, 7, 1)
    Xdot = rdip.dynamics(X, U)
    assert Xdot.shape == (6, 7)
    for k in range(6):
        A1, B1 = rdip.linearize(X[k], U[k])
        np.testing.assert_allclose(A[k], A1, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(B[k], B1, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(Xdot[k], rdip.dynamics(X[k], U[k]), rtol=1e-14, atol=1e-14)
    # A scalar u is broadcast over the batch.
    A_s, _ = rdip.linearize(X, 2.5)
    for k in range(6):
        np.testing.assert_allclose(A_s[k], rdip.linearize(X[k], 2.5)[0], rtol=1e-14, atol=1e-14)


def test_linearize_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        rdip.linearize(np.zeros(6), 0.0)
    with pytest.raises(ValueError, match="u"):
        rdip.linearize(np.zeros((3, 7)), np.zeros(2))


# ---- stability and controllability ----------------------------------------------------------


def test_ep0_is_stable():
    an = analyse_equilibrium(equilibria(2)[0])
    assert an.eigenvalues.shape == (7,)
    assert np.all(an.eigenvalues.real <= 1e-9)
    assert not an.unstable
    # The pendulum modes are lightly damped oscillations (two complex pairs).
    assert np.sum(np.abs(an.eigenvalues.imag) > 1.0) == 4


@pytest.mark.parametrize("index", [1, 2, 3])
def test_ep1_to_ep3_are_unstable(index):
    """One unstable real mode per upright link: at theta_dot = 0 the linearised pendulums are
    M q'' + C q' + K q = 0 with K the Hessian of V = h5 cos a + h7 cos(a + b), which has one
    negative eigenvalue per Up link (det K = -h5 h7 < 0 at Down-Up and Up-Down, K < 0 at
    Up-Up), and light damping keeps that count (Thomson-Tait)."""
    ep = equilibria(2)[index]
    an = analyse_equilibrium(ep)
    assert an.unstable
    assert np.sum(an.eigenvalues.real > 1.0) == sum(ep.ups)
    assert np.all(np.abs(an.eigenvalues[an.eigenvalues.real > 1.0].imag) < 1e-9)
    # The eigenvalues are those of the finite-difference Jacobian (independent of the symbolic
    # one): each within 1e-8 relative (measured <= 8e-11).
    A_fd, _ = fd_jacobians(ep.state, 0.0, Params())
    eig_fd = np.linalg.eigvals(A_fd)
    for lam in an.eigenvalues:
        assert np.abs(eig_fd - lam).min() < 1e-8 * max(abs(lam), 1.0), lam


def test_ep3_eigenvalues():
    # Up-Up: two unstable real modes, about 5.84 and 13.46 1/s with Table 1's values.
    eig = analyse_equilibrium(equilibria(2)[3]).eigenvalues
    positive = np.sort(eig.real[eig.real > 1e-6])
    np.testing.assert_allclose(positive, [5.838, 13.462], rtol=1e-3)
    np.testing.assert_allclose(np.abs(eig.imag), 0.0, atol=1e-9)


@pytest.mark.parametrize("seed", [None, 5])
def test_controllable_at_every_ep(seed):
    params = Params() if seed is None else perturbed_params(np.random.default_rng(seed))
    for ep in equilibria(2):
        an = analyse_equilibrium(ep, params)
        assert an.controllability_rank == 7, ep.name
        assert an.pbh_rank_min == 7, ep.name
        assert an.controllable


def test_controllability_matrix_detects_an_uncontrollable_pair():
    A = np.diag([1.0, 2.0, 3.0])
    B = np.array([[1.0], [1.0], [0.0]])  # the third mode is not reached
    C = controllability_matrix(A, B)
    assert C.shape == (3, 3)
    np.testing.assert_allclose(C, [[1, 1, 1], [1, 2, 4], [0, 0, 0]])
    assert np.linalg.matrix_rank(C) == 2


# ---- equivalence modulo 2 pi ----------------------------------------------------------------


def test_transition_3_end_state_is_ep3():
    ep, dist = equivalent_equilibrium([0, 2 * PI, 0, 0, 0, 0, 0])
    assert ep.name == "EP3"
    assert dist < 1e-12


def test_equivalent_equilibrium_modulo_full_turns_and_noise():
    rng = np.random.default_rng(42)
    for ep in equilibria(2):
        for _ in range(20):
            x = ep.state.copy()
            x[:3] += 2 * PI * rng.integers(-5, 6, 3)
            noise = rng.uniform(-0.05, 0.05, 2)
            x[1:3] += noise
            x[3:] = rng.uniform(-5, 5, 4)  # rates and int_theta are ignored
            found, dist = equivalent_equilibrium(x, tol=0.06)
            assert found.name == ep.name
            assert dist == pytest.approx(np.max(np.abs(noise)), abs=1e-9)


def test_equivalent_equilibrium_raises_beyond_tol():
    x = equilibria(2)[2].state.copy()
    x[1] += 0.3
    ep, dist = equivalent_equilibrium(x)  # default: no tolerance
    assert ep.name == "EP2" and dist == pytest.approx(0.3)
    with pytest.raises(ValueError, match="EP2"):
        equivalent_equilibrium(x, tol=0.1)
    # Half-way between Up and Down is pi/2 from both.
    with pytest.raises(ValueError, match=r"1\.57"):
        equivalent_equilibrium([0, PI / 2, 0, 0, 0, 0, 0], tol=1.0)


def test_equivalent_equilibrium_three_links():
    target = equilibria(3)[0b101]
    x = target.state.copy()
    x[1:4] += 2 * PI * np.array([3, -1, 2]) + 0.01
    ep, dist = equivalent_equilibrium(x, n_links=3, tol=0.02)
    assert ep.index == 0b101 and dist == pytest.approx(0.01)


# ---- wrap_angle ---------------------------------------------------------------------------


def test_wrap_angle_random():
    rng = np.random.default_rng(0)
    a = rng.uniform(-100, 100, 10_000)
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(w >= -PI) and np.all(w < PI)
    k = (a - w) / (2 * PI)
    np.testing.assert_allclose(k, np.round(k), atol=1e-12)


def test_wrap_angle_known_values():
    np.testing.assert_array_equal(
        wrap_angle([0.0, PI, -PI, 3 * PI, -3 * PI]), [0, -PI, -PI, -PI, -PI]
    )
    assert wrap_angle(2 * PI) == pytest.approx(0.0, abs=1e-15)
    assert wrap_angle(PI - 1e-9) == pytest.approx(PI - 1e-9)
    assert wrap_angle(-PI + 1e-9) == pytest.approx(-PI + 1e-9)
    assert float(wrap_angle(7.0)) == pytest.approx(7.0 - 2 * PI)


def test_wrap_angle_just_below_minus_pi():
    a = np.nextafter(-PI, -np.inf)
    w = float(wrap_angle(a))
    assert -PI <= w < PI
