"""Exact zero-order-hold discretisation, the one used by every 1 kHz design.

    (A_d, B_d) = the blocks of expm([[A, B], [0, 0]] dt)

is the exact map of x' = A x + B u over dt with u held constant; a single system (A (n, n),
B (n, m)) or a stack of them (A (M, n, n), B (M, n, m)) discretises in one call.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from rdip.core.hardware import SAMPLE_PERIOD


def zoh(A: np.ndarray, B: np.ndarray, dt: float = SAMPLE_PERIOD) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) of the same shapes as (A, B): (n, n), (n, m) or stacked (M, n, n), (M, n, m)."""
    single = A.ndim == 2
    A3, B3 = (A[None], B[None]) if single else (A, B)
    M, n, m = B3.shape
    blk = np.zeros((M, n + m, n + m))
    blk[:, :n, :n], blk[:, :n, n:] = A3, B3
    E = expm(blk * dt)
    Ad, Bd = E[:, :n, :n], E[:, :n, n:]
    return (Ad[0], Bd[0]) if single else (Ad, Bd)
