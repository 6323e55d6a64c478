"""Equilibrium points with the paper's binary naming, for any number of links, and their analysis.

For n links the state is `[theta, phi_1..phi_n, theta_dot, phi_dot_1..n, int_theta]` with relative
link angles (phi_1 from the upward vertical, phi_k relative to link k-1). EP index bits name the
links first-to-last, most significant first, Up = 1, Down = 0 (EP1 = Down-Up, EP2 = Up-Down).
A link pointing down has absolute angle -pi; relative angles are wrapped into [-pi, pi), which
reproduces the paper's equilibria (docs/reference/model.md#equilibria) (EP1 = (0, -pi, -pi)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdip.core.model import NX, linearize
from rdip.core.params import Params


def wrap_angle(angle):
    """Wrap angles [rad] into [-pi, pi). Works elementwise on arrays."""
    w = (np.asarray(angle, dtype=float) + np.pi) % (2 * np.pi) - np.pi
    # The float modulo can round up to exactly 2 pi just below -pi.
    return np.where(w >= np.pi, -np.pi, w) if np.ndim(w) else (-np.pi if w >= np.pi else float(w))


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """One equilibrium point. `state`: shape (2 n + 3,), rates and int_theta zero.
    Equality and hash go by (index, ups): the state follows from them."""

    index: int
    ups: tuple[bool, ...]
    state: np.ndarray

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Equilibrium):
            return NotImplemented
        return (self.index, self.ups) == (other.index, other.ups)

    def __hash__(self) -> int:
        return hash((self.index, self.ups))

    @property
    def name(self) -> str:
        return f"EP{self.index}"

    @property
    def label(self) -> str:
        """E.g. 'Down-Up': link 1 first."""
        return "-".join("Up" if up else "Down" for up in self.ups)

    @property
    def angles(self) -> np.ndarray:
        """(theta, phi_1, ..., phi_n) [rad]."""
        return self.state[: 1 + len(self.ups)]


def equilibria(n_links: int = 2) -> tuple[Equilibrium, ...]:
    """All 2**n_links equilibria, ordered by index."""
    if n_links < 1:
        raise ValueError(f"n_links: expected >= 1, got {n_links}")
    points = []
    for index in range(2**n_links):
        ups = tuple(bool(index >> (n_links - 1 - k) & 1) for k in range(n_links))
        absolute = np.array([0.0 if up else -np.pi for up in ups])
        relative = np.diff(absolute, prepend=0.0)
        state = np.zeros(2 * (n_links + 1) + 1)
        state[1 : 1 + n_links] = wrap_angle(relative)
        points.append(Equilibrium(index, ups, state))
    return tuple(points)


def equilibrium_by_name(name: str, n_links: int = 2) -> Equilibrium:
    """Look up 'EP0'..'EP{2^n - 1}'."""
    for ep in equilibria(n_links):
        if ep.name == name.strip().upper():
            return ep
    names = ", ".join(ep.name for ep in equilibria(n_links))
    raise KeyError(f"unknown equilibrium {name!r} (expected one of {names})")


def equivalent_equilibrium(x, n_links: int = 2, tol: float = np.inf) -> tuple[Equilibrium, float]:
    """The EP whose link angles equal those of state `x` modulo 2 pi most closely.

    Only the link angles decide (theta, rates and int_theta are ignored). Returns the EP and the
    largest wrapped angle distance [rad]; raises ValueError if that distance exceeds `tol`.
    """
    x = np.asarray(x, dtype=float)
    angles = x[1 : 1 + n_links]
    best, best_dist = None, np.inf
    for ep in equilibria(n_links):
        dist = float(np.max(np.abs(wrap_angle(angles - ep.angles[1:]))))
        if dist < best_dist:
            best, best_dist = ep, dist
    if best_dist > tol:
        raise ValueError(f"state is {best_dist:.3g} rad from the nearest equilibrium {best.name}")
    return best, best_dist


def controllability_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """[B, AB, ..., A^(n-1) B], shape (n, n m)."""
    n = A.shape[0]
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


@dataclass(frozen=True)
class EquilibriumAnalysis:
    """Linearisation of the 7-state model at an EP.

    eigenvalues: (7,) complex [1/s]; unstable: any eigenvalue with real part > `tol`;
    controllability_rank: rank of [B, AB, ..., A^6 B] (full = 7); pbh_rank_min: smallest rank of
    [A - lambda I, B] over the eigenvalues (Popov-Belevitch-Hautus test, full = 7), which is far
    better conditioned than the Krylov matrix.
    """

    equilibrium: Equilibrium
    A: np.ndarray
    B: np.ndarray
    eigenvalues: np.ndarray
    unstable: bool
    controllability_rank: int
    pbh_rank_min: int

    @property
    def controllable(self) -> bool:
        return self.controllability_rank == NX and self.pbh_rank_min == NX


def analyse_equilibrium(ep: Equilibrium, params: Params | None = None, tol: float = 1e-9):
    """Eigenvalues and controllability of the linearisation at `ep` (two links, 7 states)."""
    A, B = linearize(ep.state, 0.0, params)
    eig = np.linalg.eigvals(A)
    eig = eig[np.lexsort((eig.imag, eig.real))]
    # Scale states so the Krylov matrix's columns are comparable before taking its rank.
    C = controllability_matrix(A, B)
    C = C / np.linalg.norm(C, axis=0, keepdims=True)
    rank = int(np.linalg.matrix_rank(C))
    pbh = min(int(np.linalg.matrix_rank(np.hstack([A - lam * np.eye(NX), B]))) for lam in eig)
    return EquilibriumAnalysis(ep, A, B, eig, bool(np.any(eig.real > tol)), rank, pbh)
