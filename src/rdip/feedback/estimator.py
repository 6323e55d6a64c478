"""The controller's state estimator: a Kalman filter on the error dx = x - x* (docs/reference/feedback.md).

Why a Kalman filter: velocities must come from quantised angles; at 1 kHz the 4,096 CPR
encoder of pendulum 2 makes finite differences jump by 1.5 rad/s per count, and the hold gains
on beta_dot reach ~100 s, so filtered differencing either lags or injects tens of rad/s^2. A
Kalman filter on the error dynamics around the reference, using the same (A_d, B_d) as the LQ
design, gives smooth, lag-free rate estimates and compensates the computation delay by
prediction. Measurement noise: quantisation, (2 pi / CPR)^2 / 12; process noise on the rates
covers model mismatch (`W_RATES`).

The filter estimates the NE = 6 angles and rates; the integral of theta (the 7th state) is the
controller's own. Every gain here is precomputed into the schedule's tables
(rdip.feedback.schedule); the runtime only multiplies.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from rdip.core.hardware import ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.feedback.discretize import zoh

NE = 6  # estimated states: angles and rates; int_theta is the controller's own integral
C = np.zeros((3, NE))
C[0, 0] = C[1, 1] = C[2, 2] = 1.0
# Process noise per sample on (theta_dot, alpha_dot, beta_dot) [rad/s]: acceleration errors of
# ~3, 30, 30 rad/s^2 over 1 ms (parameter mismatch, actuator lag, unmodelled friction).
W_RATES = np.array([3e-3, 3e-2, 3e-2])


def measurement_noise(quantised: bool, noise_std: float = 0.0) -> np.ndarray:
    """(3, 3) encoder noise covariance [rad^2]: quantisation (or none) plus `noise_std` [rad]."""
    q = ENCODER_RESOLUTION
    var = (q**2 / 12 if quantised else np.full(3, 1e-12)) + noise_std**2
    return np.diag(var)


def process_noise(rate_noise=W_RATES) -> np.ndarray:
    """(6, 6) process noise per sample from `rate_noise` (3,) on the rates [rad/s]; the angles
    get the rates' noise integrated over half a sample."""
    w = np.asarray(rate_noise, dtype=float)
    W = np.zeros((NE, NE))
    W[3:6, 3:6] = np.diag(w**2)
    W[0:3, 0:3] = np.diag((w * SAMPLE_PERIOD / 2) ** 2)
    return W


def hold_filter(hold, V: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A hold's model and filter as the controller runs them: Ad (7, 7), Bd (7, 1) and the
    steady Kalman gain L (6, 3) for measurement noise V (3, 3) and process noise W (6, 6)."""
    Ad, Bd = zoh(hold.A, hold.B, SAMPLE_PERIOD)
    return Ad, Bd, steady_kalman(Ad[:NE, :NE], W, V)


def steady_prior(Ad: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The steady predicted covariance (6, 6) of x+ = Ad x + w, y = C x + v."""
    return solve_discrete_are(Ad.T, C.T, W, V)


def steady_kalman(Ad: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Steady-state Kalman update gain (6, 3) of x+ = Ad x + w, y = C x + v (6 states)."""
    S = steady_prior(Ad, W, V)
    return S @ C.T @ np.linalg.inv(C @ S @ C.T + V)


def tracking_kalman(Ad: np.ndarray, W: np.ndarray, V: np.ndarray, S0: np.ndarray) -> np.ndarray:
    """Time-varying Kalman update gains (n, 6, 3) along Ad (n, 6, 6); gain j updates the
    prediction made with Ad[j-1] (j = 0 uses S0 as the predicted covariance)."""
    n = Ad.shape[0]
    L = np.empty((n, NE, 3))
    S = S0
    for j in range(n):
        G = S @ C.T @ np.linalg.inv(C @ S @ C.T + V)
        L[j] = G
        S = (np.eye(NE) - G @ C) @ S
        S = Ad[j] @ S @ Ad[j].T + W
    return L
