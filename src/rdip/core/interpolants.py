"""The polynomial interpolants of direct collocation (Kelly, SIAM Review 59, 2017, section 4
and appendix), written once for CasADi symbols and NumPy arrays alike.

On a segment [t_k, t_k + h] with s = (t - t_k) / h in [0, 1]:

    hermite_cubic      x(s) through (x_0, f_0), (x_1, f_1): the Hermite-Simpson state
    hermite_cubic_rate dx/dt of it
    quadratic          u(s) through (0, u_0), (1/2, u_m), (1, u_1): the Hermite-Simpson input
                       (and the input of the accurate propagation in `rdip.core.integrate`)
    linear             u(s) from u_0 to u_1: the trapezoidal input, the 1 kHz file's input
    trapezoid_state    x(s) = x_0 + f_0 h s + (f_1 - f_0) h s^2 / 2: the trapezoidal state
    trapezoid_rate     dx/dt of it
    trapezoid_midpoint trapezoid_state at s = 1/2, x_0 + h/2 f_0 + h/8 (f_1 - f_0)

f_0, f_1 are time derivatives; with `h = 1` the derivative arguments are derivatives with
respect to s (the collocation constraints pass f h). Arguments broadcast: s may be a float,
an (M,) or an (M, 1) array, the values (M, n) arrays or CasADi expressions.
"""

from __future__ import annotations


def hermite_cubic(x0, x1, f0, f1, s, h=1.0):
    """Cubic Hermite at s in [0, 1] from end values x0, x1 and end derivatives f0, f1 [per s
    when h = 1, per second with the segment length h]."""
    return (
        (2 * s**3 - 3 * s**2 + 1) * x0
        + (s**3 - 2 * s**2 + s) * h * f0
        + (-2 * s**3 + 3 * s**2) * x1
        + (s**3 - s**2) * h * f1
    )


def hermite_cubic_rate(x0, x1, f0, f1, s, h):
    """d/dt of `hermite_cubic` at s (segment length h [s])."""
    return (
        (6 * s**2 - 6 * s) * x0 / h
        + (3 * s**2 - 4 * s + 1) * f0
        + (-6 * s**2 + 6 * s) * x1 / h
        + (3 * s**2 - 2 * s) * f1
    )


def quadratic(u0, um, u1, s):
    """Quadratic through (0, u0), (1/2, um), (1, u1) at s."""
    return 2 * (s - 0.5) * (s - 1) * u0 - 4 * s * (s - 1) * um + 2 * s * (s - 0.5) * u1


def linear(u0, u1, s):
    """Straight line from u0 (s = 0) to u1 (s = 1)."""
    return (1 - s) * u0 + s * u1


def trapezoid_state(x0, f0, f1, s, h):
    """The trapezoidal transcription's quadratic state, x0 + f0 tau + tau^2 / (2 h) (f1 - f0)
    with tau = s h [s]."""
    tau = s * h
    return x0 + f0 * tau + tau**2 / (2 * h) * (f1 - f0)


def trapezoid_rate(f0, f1, s):
    """d/dt of `trapezoid_state`: the derivative is linear, f0 + s (f1 - f0)."""
    return f0 + s * (f1 - f0)


def trapezoid_midpoint(x0, f0, f1, h):
    """`trapezoid_state` at s = 1/2 in closed form (the collocation constraint's point)."""
    return x0 + h / 2 * f0 + h / 8 * (f1 - f0)
