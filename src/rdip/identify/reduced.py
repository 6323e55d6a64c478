"""The two models the estimator fits, both derived from the one definition in `rdip.core.model`.

Double pendulum: `rdip.core.model.continuous_dynamics` itself, 7 states
`x = [theta, alpha, beta, theta_dot, alpha_dot, beta_dot, int_theta]`.

Single pendulum (pendulum 2 removed, the paper's section 2.3 set-up): the double pendulum's
Lagrangian with pendulum 2 massless. Concretely, `rdip.core.model.pendulum_terms` is evaluated on the
parameter vector with M2, Ixx2, Iyy2, Izz2, Ixz2, c2 and fc2 set to zero (the vector bypasses `Params`
validation; it never leaves this module). Then h2 = h4 = h6 = h7 = h9 = 0, the coupling
m12 = h6 + h4 cos(beta) vanishes and the alpha row of `n u + M q_ddot + d = 0` no longer depends on
beta; with M2 = 0 it reads

    h3 alpha_ddot + h1 cos(alpha) u + c1 alpha_dot + fc1 tanh(alpha_dot / w_eps)
        - h5 sin(alpha) - thd^2 h8/2 sin(2 alpha) = 0

with h1 = M1 l1 r1 - Ixz1, h3 = Ixx1 + M1 l1^2, h5 = g M1 l1, h8 = M1 l1^2 + Iyy1 - Izz1. Dividing
by h3 gives the paper's eq. 3 with z1 = h5/h3 = m g l / (Ixx + m l^2) and z2 = c1/h3, plus the two
rotary terms the cart form lacks: the input gain h1/h3 (the cart form's z1/g) and the centrifugal
term h8/(2 h3) thd^2 sin(2 alpha). Nothing here is a hand-written copy of the equations: the
expression is taken from `pendulum_terms` row 0 (tests/test_identification_model.py checks the
structure and that beta drops out).

Single-pendulum state `xs = [theta, alpha, theta_dot, alpha_dot]`, units [rad, rad, rad/s, rad/s];
input u = theta_ddot [rad/s^2]; p = Params.vector() (NP,), pendulum-2 entries ignored.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from rdip.core.model import NP, continuous_dynamics, h_terms, pendulum_terms
from rdip.core.params import Params

# Fields that describe pendulum 2; zeroed to remove it.
PENDULUM2_FIELDS = ("M2", "Ixx2", "Iyy2", "Izz2", "Ixz2", "c2", "fc2")
_INDEX = Params.index()


def without_pendulum2(p):
    """p (CasADi SX/MX or NumPy, (NP,)) with pendulum 2's mass, inertias and friction set to 0."""
    if isinstance(p, np.ndarray):
        q = np.asarray(p, dtype=float).copy()
        for name in PENDULUM2_FIELDS:
            q[_INDEX[name]] = 0.0
        return q
    parts = [0 if name in PENDULUM2_FIELDS else p[i] for i, name in enumerate(Params.names())]
    return ca.vertcat(*parts)


def _full_state(xs):
    """Embed xs = [theta, alpha, theta_dot, alpha_dot] as the 7-state with beta = beta_dot = 0."""
    return ca.vertcat(xs[0], xs[1], 0, xs[2], xs[3], 0, 0)


def single_pendulum_terms(xs, p):
    """(m, n, d) of the single-pendulum equation m alpha_ddot + n u + d = 0 (CasADi scalars):
    row 0 of `pendulum_terms` with pendulum 2 removed (`without_pendulum2`)."""
    M, n, d = pendulum_terms(_full_state(xs), without_pendulum2(p))
    return M[0, 0], n[0], d[0]


def single_pendulum_dynamics(xs, u, p):
    """xs_dot (4,) of the single rotary pendulum, CasADi."""
    m, n, d = single_pendulum_terms(xs, p)
    return ca.vertcat(xs[2], xs[3], u, -(n * u + d) / m)


def single_pendulum_coefficients(params: Params | np.ndarray) -> dict[str, float]:
    """The four numbers the single-pendulum record depends on, from `h_terms` with M2 = 0:
    z1 = h5/h3 [1/s^2], z2 = c1/h3 [1/s], the input gain b = h1/h3 and the centrifugal
    coefficient k = h8/h3 (both dimensionless).
    With the arm at rest only z1 and z2 act (the paper's eq. 4)."""
    p = params.vector() if isinstance(params, Params) else np.asarray(params, dtype=float)
    h = h_terms(without_pendulum2(p))
    h3 = float(h["h3"])
    return {
        "z1": float(h["h5"]) / h3,
        "z2": float(h["c1"]) / h3,
        "b": float(h["h1"]) / h3,
        "k": float(h["h8"]) / h3,
    }


@dataclass(frozen=True)
class ReducedModel:
    """A model the estimator can simulate: its state layout and CasADi right-hand side.

    `angle_index` / `rate_index`: positions of the fitted pendulum angles and their rates in the
    state; `arm_index` = (theta, theta_dot) positions; `outputs` names the fitted angles.
    """

    name: str
    nx: int
    outputs: tuple[str, ...]
    angle_index: tuple[int, ...]
    rate_index: tuple[int, ...]
    arm_index: tuple[int, int]

    def rhs(self, x, u, p):
        if self.name == "single":
            return single_pendulum_dynamics(x, u, p)
        return continuous_dynamics(x, u, p)

    @functools.cached_property
    def f(self) -> ca.Function:
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u")
        p = ca.SX.sym("p", NP)
        return ca.Function(f"ident_{self.name}_f", [x, u, p], [self.rhs(x, u, p)])

    def initial_state(self, theta, theta_dot, angles, rates) -> np.ndarray:
        x = np.zeros(self.nx)
        x[self.arm_index[0]], x[self.arm_index[1]] = theta, theta_dot
        x[list(self.angle_index)] = angles
        x[list(self.rate_index)] = rates
        return x


SINGLE = ReducedModel("single", 4, ("alpha",), (1,), (3,), (0, 2))
DOUBLE = ReducedModel("double", 7, ("alpha", "beta"), (1, 2), (4, 5), (0, 3))


# Identifying pendulum k: the fields measured on the bench (mass, pivot-to-CoM distance), those
# estimated from the recording by default (inertia about the arm axis, viscous joint friction)
# and the joint's Coulomb friction, estimated beside them where the record separates it from
# the viscous one (rdip.identify.estimate.identify's `optional`; docs/reference/identification.md).
MEASURED_FIELDS = {1: ("M1", "l1"), 2: ("M2", "l2")}
DEFAULT_FREE = {1: ("Ixx1", "c1"), 2: ("Ixx2", "c2")}
COULOMB_FREE = {1: ("fc1",), 2: ("fc2",)}


def get_model(pendulums: int) -> ReducedModel:
    """SINGLE for a recording of pendulum 1 alone, DOUBLE for both pendulums."""
    return {1: SINGLE, 2: DOUBLE}[pendulums]
