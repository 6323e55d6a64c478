"""Hold gains that keep a hold stable when the rig's parameters are off.

rdip.feedback.hold designs the LQ hold for the nominal model. Flown as the controller flies it
(the steady Kalman filter, the one-sample computation delay, the drive's first-order lag), the
LQR gain of the default design keeps EP0-EP2 stable on every rig drawn with all parameters
+-12 % off, but EP3 (both pendulums up) loses a slow arm mode to an unstable ~3.5 Hz
oscillation on ~1 % of rigs at +-10 % and ~6 % at +-12 % (docs/feedback.md#a-hold-robust-to-
parameter-errors). No choice of LQR weights fixes it.

`robust_hold_gain` keeps the LQR gain's structure and rescales its seven entries,
K = K_lqr diag(exp(s)), until the loop of every one of `SAMPLES` rigs drawn within +-level
(`perturbed_params`, on a seed of its own, disjoint from the evaluation and tuning seeds)
decays at least at DECAY, while the nominal rig's loop stays (within NOMINAL_SHARE) as fast as
the LQR gain makes it: Powell's method on

    sum_i max(0, sigma_i(K) + DECAY)^2 + W_NOMINAL max(0, sigma_0(K) - NOMINAL_SHARE sigma_0(K_lqr))^2
    + REG |s|^2,

sigma = ln(spectral radius of the loop) / dt [1/s], i over the sampled rigs, 0 the nominal.
(The nominal term matters: without it the search slows the arm's return to the equilibrium,
and the transitions that start from the hold lose what the hold gains.) Where the LQR gain
meets it all, s = 0.

The loop (`hold_loops`, 15 states): the rig's 6 states linearised at the equilibrium with its
parameters and the drive's lagged acceleration; the filter's 6-state prediction, the integral
of theta and the command in flight. It reproduces, to the sign of sigma, which rigs the
nonlinear closed loop loses in the hold (tests/test_robust_hold.py).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import minimize

from rdip.core.model import linearize
from rdip.core.params import Params

SAMPLES = 200  # rigs the gain is made stable on
SEED = 6161  # their draws: default_rng([SEED, i]), disjoint from the benchmark's seeds
DECAY = 0.05  # 1/s: the slowest decay every sampled loop must reach
NOMINAL_SHARE = 0.95  # of the LQR gain's slowest decay on the nominal rig, kept
W_NOMINAL = 100.0
REG = 0.1  # weight of |s|^2: stay near the LQR gain
MAX_EVALUATIONS = 800
NS = 6  # the rig's states in the loop (the integral of theta is the controller's)


@dataclass(frozen=True)
class RobustHold:
    """A hold gain made robust at one equilibrium. K: (1, 7); scale: (7,) = K / K_lqr;
    unstable_before / unstable_after: fractions of the sampled rigs whose loop is unstable
    (sigma > 0) with the LQR gain and with K; slow_before / slow_after: those decaying slower
    than DECAY (sigma > -DECAY)."""

    K: np.ndarray
    scale: np.ndarray
    unstable_before: float
    unstable_after: float
    slow_before: float
    slow_after: float


def sampled_rigs(params: Params, level: float, n: int = SAMPLES, seed: int = SEED) -> list[Params]:
    """n rigs with every physical parameter drawn uniformly within +-level (relative)."""
    from rdip.rig.plant import perturbed_params

    return [perturbed_params(params, level, np.random.default_rng([seed, i])) for i in range(n)]


def rig_step(A: np.ndarray, B: np.ndarray, lag: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One sample of the rig, x = (6 states, delivered acceleration a), under a command held
    over the sample: (F (7, 7), G (7,)). A (>= 6, >= 6), B (>= 6, 1) the model's linearisation;
    lag [s] the drive's first-order lag (0: a is the command itself)."""
    M = np.zeros((NS + 2, NS + 2))
    M[:NS, :NS] = A[:NS, :NS]
    if lag > 0:
        M[:NS, NS] = B[:NS, 0]
        M[NS, NS], M[NS, NS + 1] = -1.0 / lag, 1.0 / lag
        E = expm(M * dt)
        return E[: NS + 1, : NS + 1], E[: NS + 1, NS + 1]
    M[:NS, NS + 1] = B[:NS, 0]  # the command acts directly; a only records it
    E = expm(M * dt)
    F, G = E[: NS + 1, : NS + 1], E[: NS + 1, NS + 1].copy()
    F[NS, :], G[NS] = 0.0, 1.0
    return F, G


def controller_rows(Ad: np.ndarray, Bd: np.ndarray, L: np.ndarray) -> np.ndarray:
    """The controller's one-step map N (7, 15) from the loop state to its predicted error
    (6 states and the integral) at the next sample, with one sample of computation delay:
    the filter corrects its prediction with the angles, then predicts under the command in
    flight. Ad (7, 7), Bd (7,) the hold's model; L (6, 3) the filter's gain."""
    C = np.zeros((3, NS))
    C[0, 0] = C[1, 1] = C[2, 2] = 1.0
    N = np.zeros((NS + 1, 15))
    N[:, 0:NS] = Ad[:, :NS] @ (L @ C)  # the measured angles, through the correction
    N[:, 7:13] = Ad[:, :NS] @ (np.eye(NS) - L @ C)  # the prediction
    N[:, 13] = Ad[:, NS]  # the integral of theta
    N[:, 14] = Bd  # the command in flight
    return N


def hold_loops(steps, Ad: np.ndarray, Bd: np.ndarray, L: np.ndarray) -> np.ndarray:
    """(n, 15, 15) loops without their command row (set by `with_gain`), one per rig step
    (F, G) of `rig_step`. State: rig (7), prediction (6), integral (1), command in flight (1)."""
    N = controller_rows(Ad, Bd, L)
    Z = np.zeros((len(steps), 15, 15))
    for i, (F, G) in enumerate(steps):
        Z[i, 0:7, 0:7] = F
        Z[i, 0:7, 14] = G
    Z[:, 7:14, :] = N
    return Z


def with_gain(loops: np.ndarray, N: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The loops with the command row u = -K (predicted error): K (7,) or (1, 7)."""
    Z = loops.copy()
    Z[:, 14, :] = -np.ravel(K) @ N
    return Z


def slowest_decay(loops: np.ndarray, dt: float) -> np.ndarray:
    """sigma (n,) [1/s]: ln of each loop's spectral radius over dt (> 0: unstable)."""
    rho = np.abs(np.linalg.eigvals(loops)).max(axis=1)
    return np.log(rho) / dt


def robust_hold_gain(
    ep_state: np.ndarray,
    K_lqr: np.ndarray,
    Ad: np.ndarray,
    Bd: np.ndarray,
    L: np.ndarray,
    params: Params,
    level: float,
    lag: float,
    dt: float,
    decay: float = DECAY,
) -> RobustHold:
    """The hold gain at the equilibrium `ep_state` (7,) robust to +-level on every parameter
    (module docstring). K_lqr (1, 7) the LQ gain; Ad (7, 7), Bd (7,), L (6, 3) the hold's model
    and filter gain as the controller runs them; lag [s] the drive's; dt [s] the sample.
    Remembered per process: a tour's schedule, and each transition's alone, ask again."""
    key = hashlib.sha256(
        b"".join(
            np.ascontiguousarray(a, dtype=float).tobytes()
            for a in (ep_state, K_lqr, Ad, Bd, L, params.vector(), (level, lag, dt, decay))
        )
    ).hexdigest()
    if key not in _MEMO:
        _MEMO[key] = _robust_hold_gain(ep_state, K_lqr, Ad, Bd, L, params, level, lag, dt, decay)
    return _MEMO[key]


_MEMO: dict[str, RobustHold] = {}


def _robust_hold_gain(ep_state, K_lqr, Ad, Bd, L, params, level, lag, dt, decay) -> RobustHold:
    steps = []
    for p in [params, *sampled_rigs(params, level)]:
        A, B = linearize(ep_state, 0.0, p)
        steps.append(rig_step(A, B, lag, dt))
    loops = hold_loops(steps, Ad, Bd, L)
    N = controller_rows(Ad, Bd, L)
    k0 = np.ravel(K_lqr)

    def sigma(s):
        return slowest_decay(with_gain(loops, N, k0 * np.exp(s)), dt)

    sig0 = sigma(np.zeros(7))
    nominal_target = NOMINAL_SHARE * sig0[0]

    def cost(s):
        sg = sigma(s)
        return float(
            np.sum(np.maximum(sg[1:] + decay, 0.0) ** 2)
            + W_NOMINAL * max(sg[0] - nominal_target, 0.0) ** 2
            + REG * np.sum(s**2)
        )

    s = np.zeros(7)
    if np.any(sig0[1:] > -decay):
        res = minimize(cost, s, method="Powell", options={"maxfev": MAX_EVALUATIONS, "xtol": 1e-2})
        s = res.x
    before, after = sig0[1:], sigma(s)[1:]
    return RobustHold(
        (k0 * np.exp(s))[None, :],
        np.exp(s),
        float(np.mean(before > 0)),
        float(np.mean(after > 0)),
        float(np.mean(before > -decay)),
        float(np.mean(after > -decay)),
    )
