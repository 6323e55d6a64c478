"""Physics along simulations: energy conservation, dissipation and the Jacobi integral.

Every simulation integrates `rdip.dynamics` (u = 0) with SciPy's DOP853 at rtol = atol = 1e-12
over 10 s, sampled on a 1 ms grid. Energies are normalised by the potential amplitude
E_SCALE = h5 + h7 (V = h5 cos a + h7 cos(a+b) spans [-E_SCALE, E_SCALE]; 0.517 J for Params()).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rdip
from rdip.core.model import h_terms

T_END = 10.0
GRID = np.linspace(0.0, T_END, 10_001)
RTOL = ATOL = 1e-12
# A large swing: pendulum 1 about 0.64 rad from upright, pendulum 2 bent by 1 rad, both moving.
X0_SWING = np.array([0.0, -np.pi + 2.5, 1.0, 0.0, 2.0, -3.0, 0.0])
THD_TURN = 3.0  # rad/s, constant arm rate of the Jacobi-integral case (u = 0 keeps it constant)


def _scale(params: rdip.Params) -> float:
    h = h_terms(params.vector())
    return float(h["h5"] + h["h7"])


def _simulate(rhs, x0: np.ndarray):
    sol = solve_ivp(rhs, (0.0, T_END), x0, method="DOP853", rtol=RTOL, atol=ATOL, t_eval=GRID)
    assert sol.success, sol.message
    assert sol.y.shape == (x0.size, GRID.size)
    return sol


def _rhs(params: rdip.Params):
    return lambda t, x: rdip.dynamics(x, 0.0, params)


def _rhs_with_dissipation(params: rdip.Params):
    """State augmented with D(t) = int_0^t (c1 alpha_dot^2 + c2 beta_dot^2) dt, the energy the
    joint friction has dissipated."""
    c1, c2 = params.c1, params.c2

    def rhs(t, z):
        x = z[:7]
        return np.append(rdip.dynamics(x, 0.0, params), c1 * x[4] ** 2 + c2 * x[5] ** 2)

    return rhs


def _rhs_misprinted(params: rdip.Params):
    """The paper's PRINTED d2 (sin(2a+2b) in place of sin(2a+b) in its last bracket), built from
    the package's mass-matrix form: d2 -> d2 - thd^2 h4/2 (sin(2a+2b) - sin(2a+b)); u = 0."""
    h4 = float(h_terms(params.vector())["h4"])

    def rhs(t, x):
        M, _, d = rdip.mass_matrix_form(x, params)  # n u drops out: u = 0
        a, b, thd = x[1], x[2], x[3]
        d = d.copy()
        d[1] -= thd**2 * h4 / 2 * (np.sin(2 * a + 2 * b) - np.sin(2 * a + b))
        qdd = np.linalg.solve(M, -d)
        return np.array([x[3], x[4], x[5], 0.0, qdd[0], qdd[1], x[0]])

    return rhs


@pytest.fixture(scope="module")
def frictionless() -> rdip.Params:
    return rdip.Params().replace(c1=0.0, c2=0.0)


def test_energy_conserved_without_friction(frictionless):
    """Arm at rest, u = 0, c1 = c2 = 0, large swing: max |E(t) - E(0)| / (h5 + h7) < 1e-8 over
    10 s. The Jacobi integral coincides with E when theta_dot = 0."""
    p = frictionless
    sol = _simulate(_rhs(p), X0_SWING)
    assert np.all(sol.y[3] == 0.0)  # theta_dot stays zero
    E = rdip.energy(sol.y.T, p)
    # The motion really is a large one: pendulum 1 swings through a wide range.
    assert np.ptp(sol.y[1]) > 1.0
    drift = np.max(np.abs(E - E[0])) / _scale(p)
    print(
        f"frictionless energy drift over {T_END:g} s: {drift:.2e} of h5 + h7 "
        f"(E0 = {E[0]:.4f} J, scale {_scale(p):.4f} J)"
    )
    assert drift < 1e-8
    np.testing.assert_allclose(rdip.jacobi_integral(sol.y.T, p), E, rtol=0, atol=1e-14)


@pytest.mark.parametrize("friction_factor", [1.0, 1000.0])
def test_energy_never_increases_with_friction(friction_factor):
    """Friction on (Table 1's, and 1000x larger), u = 0, arm at rest: E on the 1 ms grid never
    increases (tolerance 1e-12 of h5 + h7 per step), decreases overall, and obeys the power
    balance E(t) + D(t) = E(0) (D: dissipated energy, integrated alongside) to 1e-8 of h5 + h7."""
    base = rdip.Params()
    p = base.replace(c1=base.c1 * friction_factor, c2=base.c2 * friction_factor)
    scale = _scale(p)
    sol = _simulate(_rhs_with_dissipation(p), np.append(X0_SWING, 0.0))
    E = rdip.energy(sol.y[:7].T, p)
    D = sol.y[7]
    steps = np.diff(E) / scale
    loss = (E[0] - E[-1]) / scale
    balance = np.max(np.abs(E + D - E[0])) / scale
    print(
        f"friction x{friction_factor:g}: largest step {steps.max():.2e}, total loss {loss:.3e}, "
        f"power-balance error {balance:.2e} (all relative to h5 + h7)"
    )
    assert steps.max() <= 1e-12
    assert balance < 1e-8
    assert loss > 1e-3  # Table 1's friction alone already dissipates ~1 % of the scale in 10 s
    if friction_factor > 1.0:
        assert np.all(steps < 0.0)  # strictly decreasing on the grid
        assert loss > 0.5  # visibly damped


def test_jacobi_integral_conserved_with_turning_arm(frictionless):
    """Arm turning at a constant 3 rad/s (u = 0), no friction: the Jacobi integral T2 - T0 + V is
    conserved to 1e-8 of h5 + h7, the total energy is not (it varies by > 1e-2 of the scale, over
    1e4 times the Jacobi drift), and the paper's printed d2 violates the Jacobi integral by over
    1e3 times more than the corrected model."""
    p = frictionless
    scale = _scale(p)
    x0 = X0_SWING.copy()
    x0[3] = THD_TURN
    sol = _simulate(_rhs(p), x0)
    assert np.all(sol.y[3] == THD_TURN)  # theta_dot stays constant exactly
    J = rdip.jacobi_integral(sol.y.T, p)
    E = rdip.energy(sol.y.T, p)
    j_drift = np.max(np.abs(J - J[0])) / scale
    e_var = np.max(np.abs(E - E[0])) / scale

    bad = _simulate(_rhs_misprinted(p), x0)
    J_bad = rdip.jacobi_integral(bad.y.T, p)
    j_bad = np.max(np.abs(J_bad - J_bad[0])) / scale
    print(
        f"turning arm ({THD_TURN:g} rad/s): Jacobi drift {j_drift:.2e}, energy variation "
        f"{e_var:.3e}, misprinted-d2 Jacobi drift {j_bad:.3e} (all relative to h5 + h7)"
    )
    assert j_drift < 1e-8
    assert e_var > 1e-2
    assert e_var > 1e4 * j_drift
    assert j_bad > 1e-3
    assert j_bad > 1e3 * j_drift


def _rhs_with_coulomb_dissipation(params: rdip.Params):
    """State augmented with D(t) = int_0^t P dt, P = c1 ad^2 + fc1 ad tanh(ad / w_eps) +
    c2 bd^2 + fc2 bd tanh(bd / w_eps): the power the joint friction takes (written out here,
    independently of rdip.core.model, from the friction law of docs/reference/model.md#joint-friction)."""
    from rdip.core.model import COULOMB_RATE as W

    p = params

    def power(ad, bd):
        return (
            p.c1 * ad**2
            + p.fc1 * ad * np.tanh(ad / W)
            + p.c2 * bd**2
            + p.fc2 * bd * np.tanh(bd / W)
        )

    def rhs(t, z):
        x = z[:7]
        return np.append(rdip.dynamics(x, 0.0, params), power(x[4], x[5]))

    return rhs, power


@pytest.mark.parametrize("viscous", [False, True], ids=["coulomb-only", "coulomb-and-viscous"])
def test_coulomb_friction_dissipates_at_its_power(viscous):
    """Coulomb friction fc1 = 2e-4, fc2 = 1e-4 N m (20 times the rig profile's) with the
    viscous c1, c2 off (or on), arm at rest, u = 0, large swing: at every point of the 1 ms
    grid dE/dt along the model's flow (a central difference of E over +-1 us of xdot) equals
    -P(x) to 2e-5 of its peak, E never increases, and E(t) + D(t) stays E(0) to 1e-8 of h5 + h7;
    the friction takes a visible share of the energy."""
    base = rdip.Params()
    p = base.replace(fc1=2e-4, fc2=1e-4, **({} if viscous else {"c1": 0.0, "c2": 0.0}))
    scale = _scale(p)
    rhs, power = _rhs_with_coulomb_dissipation(p)
    sol = _simulate(rhs, np.append(X0_SWING, 0.0))
    E = rdip.energy(sol.y[:7].T, p)
    D = sol.y[7]
    P = power(sol.y[4], sol.y[5])
    X = sol.y[:7].T
    xdot = rdip.dynamics(X, 0.0, p)
    # The swing spins pendulum 2 at up to 50 rad/s: kinetic energies of J against a friction
    # power of 1e-2 W, so the quotient's truncation (h^2) and rounding (eps E / h) are ~6e-6 of P.
    h = 1e-6  # s
    dE = (rdip.energy(X + h * xdot, p) - rdip.energy(X - h * xdot, p)) / (2 * h)
    rate_err = np.max(np.abs(dE + P)) / P.max()
    balance = np.max(np.abs(E + D - E[0])) / scale
    loss = (E[0] - E[-1]) / scale
    print(
        f"Coulomb (viscous {'on' if viscous else 'off'}): dE/dt vs -P {rate_err:.2e} of peak P "
        f"({P.max():.3e} W), balance {balance:.2e}, loss {loss:.3e} of h5 + h7"
    )
    assert np.all(P >= 0)
    assert rate_err < 2e-5
    assert balance < 1e-8
    assert np.diff(E).max() / scale <= 1e-12
    assert loss > 1e-2


def test_energy_conserved_with_zero_coulomb_and_viscous_friction():
    """fc = c = 0 explicitly (the Coulomb fields set, to 0): the same conservation as without
    them, and the same trajectory bit for bit as the default field values."""
    p = rdip.Params().replace(c1=0.0, c2=0.0, fc1=0.0, fc2=0.0)
    sol = _simulate(_rhs(p), X0_SWING)
    E = rdip.energy(sol.y.T, p)
    assert np.max(np.abs(E - E[0])) / _scale(p) < 1e-8
    np.testing.assert_array_equal(
        rdip.dynamics(sol.y.T, 0.0, p),
        rdip.dynamics(sol.y.T, 0.0, rdip.Params().replace(c1=0.0, c2=0.0)),
    )
