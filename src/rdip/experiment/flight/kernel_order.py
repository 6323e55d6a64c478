"""Does numpy sum its small products in the order the compiled loop's fallback emulates?

Without numpy's own OpenBLAS to call (`rdip.experiment.flight.compiled.numpy_blas`, or `blas=False`),
rdip_loop.c computes `A @ x` and `a @ b` in the order measured for OpenBLAS 0.3's Haswell /
SkylakeX kernels (its comment has it). OpenBLAS releases and CPUs differ in that order (the
0.3.31 Haswell kernel sums `a @ b` of fewer than 16 terms without FMA, where earlier releases
fused them), so bit-identity on that path holds only where numpy agrees with the emulation.
`kernel_order_matches` checks, on random products of the controller's shapes, with the same
arithmetic done exactly here (an FMA is one rounding of the exact a b + c).
"""

from __future__ import annotations

import functools
from fractions import Fraction

import numpy as np

# (rows, cols) of the controller's products: L @ innov, Ad @ full, G @ c, L_c @ innov.
GEMV_SHAPES = ((6, 3), (7, 7), (7, 12), (12, 3))
DOT_SIZES = (3, 7, 12)


def _fma(a: float, b: float, c: float) -> float:
    return float(Fraction(a) * Fraction(b) + Fraction(c))


def _gemv_row(a, x, group: int) -> float:
    cols = len(x)
    m3 = cols % 4
    m1 = cols - m3
    p = [0.0, 0.0, 0.0, 0.0]
    for b in range(0, m1, 4):
        if group == 4:
            for lane in range(4):
                p[lane] = _fma(a[b + lane], x[b + lane], p[lane])
        elif group == 2:
            p[0] = p[0] + a[b] * x[b]
            p[1] = p[1] + a[b + 1] * x[b + 1]
            p[0] = p[0] + a[b + 2] * x[b + 2]
            p[1] = p[1] + a[b + 3] * x[b + 3]
        else:
            for lane in range(4):
                p[lane] = p[lane] + a[b + lane] * x[b + lane]
    y = 0.0
    if m1:
        y = 0.0 + (p[0] + p[1] if group == 2 else (p[0] + p[2]) + (p[1] + p[3]))
    at, xt = a[m1:], x[m1:]
    if m3 == 1:
        y = _fma(at[0], xt[0], y)
    elif m3 == 2:
        y = y + _fma(at[0], xt[0], at[1] * xt[1])
    elif m3 == 3:
        y = y + _fma(at[2], xt[2], _fma(at[0], xt[0], at[1] * xt[1]))
    return y


def emulated_gemv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """rdip_loop.c's fallback A @ x (rows in groups of 4, 2, 1)."""
    rows = A.shape[0]
    n4 = rows - rows % 4
    out = []
    for i in range(rows):
        group = 4 if i < n4 else (2 if (rows & 2) and i < n4 + 2 else 1)
        out.append(_gemv_row(A[i].tolist(), x.tolist(), group))
    return np.array(out)


def emulated_dot(a: np.ndarray, b: np.ndarray) -> float:
    """rdip_loop.c's fallback a @ b (fewer than 16 terms): s = fma(a_i, b_i, s)."""
    s = 0.0
    for ai, bi in zip(a.tolist(), b.tolist(), strict=True):
        s = _fma(ai, bi, s)
    return s


@functools.cache
def kernel_order_matches(trials: int = 50) -> bool:
    """True when numpy's products agree bit for bit with the emulated order on `trials`
    random draws of each shape (seeded)."""
    rng = np.random.default_rng(0)
    for _ in range(trials):
        for rows, cols in GEMV_SHAPES:
            A, x = rng.standard_normal((rows, cols)), rng.standard_normal(cols)
            if not np.array_equal(A @ x, emulated_gemv(A, x)):
                return False
        for n in DOT_SIZES:
            a, b = rng.standard_normal(n), rng.standard_normal(n)
            if float(a @ b) != emulated_dot(a, b):
                return False
    return True
