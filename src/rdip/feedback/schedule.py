"""The experiment's schedule as precomputed 1 kHz phase tables (docs/feedback.md).

The tour flies the catalogue in order, one transition per cycle: hold the first start until
`FIRST_START` (5 s), transition 1, hold its end until the next cycle starts (`CYCLE` = 5 s
later), ..., and hold the last end for one more cycle; the paper's 12 transitions make a 65 s
tour (`tour_duration`). Each phase tiles a range of integer steps [start, start + n) and carries,
for every local step j, the reference x*_j, u*_j, the discrete LQ gain K_j, the ZOH model
(A_d,j, B_d,j) of the interval j -> j+1, and the Kalman update gain L_j. Everything a real-time
target needs is in these tables; the runtime (rdip.feedback.controller) only indexes and multiplies.

State estimation (why a Kalman filter): velocities must come from quantised angles; at 1 kHz the
4,096 CPR encoder of pendulum 2 makes finite differences jump by 1.5 rad/s per count, and the
hold gains on beta_dot reach ~100 s, so filtered differencing either lags or injects tens of
rad/s^2. A Kalman filter on the error dynamics around the reference, using the same (A_d, B_d)
as the LQ design, gives smooth, lag-free rate estimates and compensates the computation delay
by prediction. Measurement noise: quantisation, (2 pi / CPR)^2 / 12; process noise on the rates
covers model mismatch (W below).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from rdip.core.equilibria import Equilibrium, wrap_angle
from rdip.core.errors import RdipError
from rdip.core.hardware import ENCODER_RESOLUTION, SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.core.params import Params
from rdip.feedback.adaptive import (
    AdaptiveSettings,
    AdaptiveTables,
    adaptive_tables,
    tour_directions,
)
from rdip.feedback.discretize import zoh
from rdip.feedback.friction import hold_friction_terms
from rdip.feedback.hold import design_hold
from rdip.feedback.robust_hold import robust_hold_gain
from rdip.feedback.tracking import discrete_tracking
from rdip.feedforward.catalogue import Catalogue, Transition
from rdip.feedforward.trajectory import Trajectory

FIRST_START = 5.0  # s: the hold before the first transition
# How far [rad, rad/s] a trajectory's first and last knots may be from the phases around it
# (alpha, beta modulo 2 pi): another transition's trajectory is off by pi or more.
REFERENCE_TOL = 1e-4
CYCLE = 5.0  # s: from one transition's start to the next


def tour_duration(n_transitions: int, first_start: float = FIRST_START, cycle: float = CYCLE):
    """Length of a tour of n transitions [s]: the first hold, then one cycle per transition."""
    return first_start + cycle * n_transitions


NE = 6  # estimated states: angles and rates; int_theta is the controller's own integral
C = np.zeros((3, NE))
C[0, 0] = C[1, 1] = C[2, 2] = 1.0
# Process noise per sample on (theta_dot, alpha_dot, beta_dot) [rad/s]: acceleration errors of
# ~3, 30, 30 rad/s^2 over 1 ms (parameter mismatch, actuator lag, unmodelled friction).
W_RATES = np.array([3e-3, 3e-2, 3e-2])


def measurement_noise(quantised: bool, noise_std: float = 0.0) -> np.ndarray:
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


@dataclass(frozen=True)
class Phase:
    """One phase. Arrays have a leading axis of n (per step) or 1 (constant, holds).
    x_ref: (n+1 | 1, 7); u_ref: (n+1 | 1,); K: (n | 1, 7); Ad: (n | 1, 7, 7); Bd: (n | 1, 7);
    L: (n | 1, 6, 3) Kalman gains on the 6 estimated states; `adaptive`: the transition's
    parameter-error tables (rdip.feedback.adaptive; None: not adaptive); `friction`: a hold's
    Coulomb friction terms (rdip.feedback.friction.hold_friction_terms; None: no estimate, no
    compensation)."""

    kind: str
    start: int
    n: int
    equilibrium: Equilibrium
    transition: int | None
    x_ref: np.ndarray
    u_ref: np.ndarray
    K: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    L: np.ndarray
    u_max: float
    theta_max: float
    adaptive: AdaptiveTables | None = None
    friction: tuple[float, float, float] | None = None

    @property
    def label(self) -> str:
        if self.kind == "hold":
            return f"hold {self.equilibrium.name}"
        return f"transition {self.transition}"

    def ref(self, j: int) -> tuple[np.ndarray, float]:
        i = min(j, self.x_ref.shape[0] - 1)
        return self.x_ref[i], float(self.u_ref[i])

    def gains(self, j: int):
        i = j if self.K.shape[0] > 1 else 0
        return self.K[i], self.Ad[i], self.Bd[i], self.L[i]


@dataclass(frozen=True)
class Schedule:
    """Phases tiling steps [0, n_steps); `dt` [s]; `cycle` [s] from one transition's start to
    the next (the success of a transition is judged at the end of its cycle)."""

    phases: tuple[Phase, ...]
    n_steps: int
    dt: float
    _index: np.ndarray  # phase index of every step
    cycle: float = CYCLE
    latency_max: int = 0  # samples: > 0, the controller estimates an unknown latency up to it
    latency_offset: int = 0  # samples of that estimate the law does not predict over (the lag's)

    @property
    def duration(self) -> float:
        """The tour's length [s]."""
        return self.n_steps * self.dt

    def at(self, k: int) -> tuple[Phase, int]:
        """(phase, local step) of global step k (clamped to the last step)."""
        if k >= self.n_steps:
            k = self.n_steps - 1
        elif k < 0:
            k = 0
        ph = self._phase_list[self._index_list[k]]
        return ph, k - ph.start

    def __post_init__(self) -> None:
        # Plain lists: indexing them from the 1 kHz loop is cheaper than NumPy scalars.
        object.__setattr__(self, "_index_list", self._index.tolist())
        object.__setattr__(self, "_phase_list", list(self.phases))


def _hold_phase(
    ep: Equilibrium,
    x_ref: np.ndarray,
    start: int,
    n: int,
    hold,
    V,
    W,
    u_max,
    theta_max,
    friction=None,
    K=None,
) -> Phase:
    Ad, Bd, L = hold_filter(hold, V, W)
    return Phase(
        "hold",
        start,
        n,
        ep,
        None,
        x_ref[None, :],
        np.zeros(1),
        hold.K_d if K is None else K,
        Ad[None],
        Bd[:, 0][None],
        L[None],
        u_max,
        theta_max,
        None,
        friction,
    )


def hold_schedule(
    hold,
    seconds: float,
    u_max: float,
    theta_max: float,
    quantised: bool = True,
    noise_std: float = 0.0,
    rate_noise=W_RATES,
    K: np.ndarray | None = None,
) -> Schedule:
    """A schedule that only holds `hold`'s equilibrium for `seconds` [s] (a hold flown alone):
    limits u_max [rad/s^2] and theta_max [rad]; K (1, 7): a gain other than the LQR's."""
    n = int(round(seconds / SAMPLE_PERIOD))
    V, W = measurement_noise(quantised, noise_std), process_noise(rate_noise)
    ep = hold.equilibrium
    ph = _hold_phase(ep, ep.state[:NX].copy(), 0, n, hold, V, W, u_max, theta_max, None, K)
    return Schedule((ph,), n, SAMPLE_PERIOD, np.zeros(n, dtype=np.int32))


def hold_filter(hold, V: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A hold's model and filter as the controller runs them: Ad (7, 7), Bd (7, 1) and the
    steady Kalman gain L (6, 3) for measurement noise V (3, 3) and process noise W (6, 6)."""
    Ad, Bd = zoh(hold.A, hold.B, SAMPLE_PERIOD)
    return Ad, Bd, steady_kalman(Ad[:NE, :NE], W, V)


def steady_kalman(Ad: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Steady-state Kalman update gain (6, 3) of x+ = Ad x + w, y = C x + v (6 states)."""
    S = solve_discrete_are(Ad.T, C.T, W, V)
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


def command_ceiling(u_max: float, command_limit: float, drive_limit: float = 0.0) -> float:
    """The controller's |u| clip [rad/s^2] for a phase whose catalogue limit is `u_max`:
    `command_limit` times it, capped at `drive_limit` when that is > 0 (what the drive delivers)."""
    u = command_limit * u_max
    return min(u, drive_limit) if drive_limit > 0 else u


def build_schedule(
    catalogue: Catalogue,
    trajectories: dict[int, Trajectory],
    params: Params,
    quantised: bool = True,
    noise_std: float = 0.0,
    first_start: float = FIRST_START,
    cycle: float = CYCLE,
    dt: float = SAMPLE_PERIOD,
    designs: dict | None = None,
    holds: dict | None = None,
    rate_noise=W_RATES,
    command_limit: float = 1.0,
    adaptive: AdaptiveSettings | None = None,
    drive_lag: float = 0.0,
    drive_limit: float = 0.0,
    latency_max: float = 0.0,
    coulomb_compensation: float = 0.0,
    robust_hold: float = 0.0,
) -> Schedule:
    """Phases for the whole tour; `trajectories[number]` is each transition's knot trajectory
    (its transcription-consistent interpolant feeds the gain design). `designs`: precomputed
    `TrackingDesign`s by transition number (else the discrete recursion runs here with the
    paper's weights); `holds`: `HoldDesign`s by equilibrium name (else the paper's hold);
    `rate_noise` (3,) [rad/s]: the estimator's process noise on the rates; `command_limit`:
    the controller's |u| clip as a multiple of each transition's u limit; `adaptive`: estimate
    and compensate parameter errors along the transitions (rdip.feedback.adaptive);
    `drive_lag` [s]: the transitions' feedforward leads the drive's first-order lag,
    u* + drive_lag du*/dt, so that the acceleration the drive delivers is u* to first order;
    `drive_limit` [rad/s^2] (> 0): no phase's limit exceeds what the drive delivers, whatever
    `command_limit` asks (the supervisor brakes at the phase's limit and checks the drive
    against the commands, so a limit beyond the drive's would be a promise it cannot keep);
    `latency_max` [s] (> 0): the controller estimates a command latency beyond its known
    delay, up to this, and predicts over it (rdip.feedback.latency); `coulomb_compensation`
    (> 0): the holds estimate a Coulomb friction in joint 2 and compensate this multiple of
    it (rdip.feedback.friction); `robust_hold` (> 0): each hold's gain is the LQR gain
    rescaled so that its loop stays stable on rigs with every parameter within +-this
    (relative; rdip.feedback.robust_hold), the drive lagging by `drive_lag`."""
    V, W = measurement_noise(quantised, noise_std), process_noise(rate_noise)
    holds = dict(holds or {})

    def hold_of(ep):
        if ep.name not in holds:
            holds[ep.name] = design_hold(ep, params, dt=dt)
        return holds[ep.name]

    trs: list[Transition] = list(catalogue)

    frictions: dict[str, tuple[float, float, float]] = {}

    def friction_of(ep):
        """The hold's friction terms at `ep` (once per equilibrium), or None when off."""
        if not coulomb_compensation > 0:
            return None
        if ep.name not in frictions:
            frictions[ep.name] = hold_friction_terms(hold_of(ep), params, coulomb_compensation, dt)
        return frictions[ep.name]

    hold_gains: dict[str, np.ndarray | None] = {}

    def hold_gain_of(ep):
        """The gain the hold at `ep` flies (once per equilibrium): None for its LQR gain."""
        if not robust_hold > 0:
            return None
        if ep.name not in hold_gains:
            hd = hold_of(ep)
            Ad, Bd, L = hold_filter(hd, V, W)
            r = robust_hold_gain(
                ep.state[:NX], hd.K_d, Ad, Bd[:, 0], L, params, robust_hold, drive_lag, dt
            )
            hold_gains[ep.name] = r.K
        return hold_gains[ep.name]

    def u_limit(tr: Transition) -> float:
        return command_ceiling(tr.limits.u_max, command_limit, drive_limit)

    gains: dict[int, tuple] = {}

    def gains_of(tr):
        """(t, K, Ad, Bd) of `tr`: the given design's, else the paper's recursion (once)."""
        if tr.number not in gains:
            if designs is not None and tr.number in designs:
                d = designs[tr.number]
                gains[tr.number] = (d.t, d.K_d, d.Ad, d.Bd)
            else:
                traj = trajectories[tr.number]
                gains[tr.number] = discrete_tracking(traj, params, hold_of(tr.end).P_d, dt)[:4]
        return gains[tr.number]

    adapt = adaptive is not None and adaptive.n_dir > 0
    V_tour = S_c = None
    if adapt and adaptive.carry:
        flights = [(trajectories[tr.number], *gains_of(tr)[1:]) for tr in trs]
        V_tour = tour_directions(flights, params, adaptive.n_dir)
    n_total = int(round(tour_duration(len(trs), first_start, cycle) / dt))
    phases = []
    k = 0
    x_hold = trs[0].x0.copy()
    ep = trs[0].start
    u_max = u_limit(trs[0])
    for i, tr in enumerate(trs):
        k_start = int(round((first_start + cycle * i) / dt))
        phases.append(
            _hold_phase(
                ep,
                x_hold,
                k,
                k_start - k,
                hold_of(ep),
                V,
                W,
                u_max,
                tr.limits.theta_max,
                friction_of(ep),
                hold_gain_of(ep),
            )
        )
        traj = trajectories[tr.number]
        check_reference(tr, traj, x_hold, phases[-1].label)
        hd = hold_of(tr.end)
        t, K, Ad, Bd = gains_of(tr)
        n = K.shape[0]
        Ad_h, _ = zoh(hold_of(tr.start).A, hold_of(tr.start).B, dt)
        S0 = _steady_prior(Ad_h[:NE, :NE], W, V)
        ad = None
        if adapt:
            ad = adaptive_tables(
                traj, params, K, Ad, Bd, adaptive.Q, adaptive.R,
                adaptive.terminal_scale * hd.P_d, process_noise(adaptive.rate_noise), V, S0,
                adaptive.n_dir, adaptive.level, dt, V_tour, S_c, adaptive.bound,
            )  # fmt: skip
            if adaptive.carry:
                S_c = ad.S_c_end
            L = np.ascontiguousarray(ad.L[:, :NE, :])
        else:
            L = tracking_kalman(Ad[:, :NE, :NE], W, V, S0)
        phases.append(
            Phase(
                "transition",
                k_start,
                n,
                tr.end,
                tr.number,
                traj.state(t),
                _lead(traj, t, drive_lag, dt),
                K,
                Ad,
                Bd,
                L,
                u_limit(tr),
                tr.limits.theta_max,
                ad,
            )
        )
        k = k_start + n
        ep, x_hold, u_max = tr.end, tr.xT.copy(), u_limit(tr)
    phases.append(
        _hold_phase(
            ep,
            x_hold,
            k,
            n_total - k,
            hold_of(ep),
            V,
            W,
            u_max,
            trs[-1].limits.theta_max,
            friction_of(ep),
            hold_gain_of(ep),
        )
    )
    index = np.empty(n_total, dtype=np.int32)
    for i, ph in enumerate(phases):
        index[ph.start : ph.start + ph.n] = i
    n_lat = int(round(latency_max / dt))
    offset = int(round(drive_lag / dt)) if n_lat else 0
    return Schedule(tuple(phases), n_total, dt, index, cycle, n_lat, offset)


class ScheduleError(RdipError, ValueError):
    """A schedule that must not be flown; the message names the transition."""


def check_reference(tr: Transition, traj: Trajectory, x_before: np.ndarray, before: str) -> None:
    """Refuse, before flying, a trajectory that does not start where the phase before it
    (`before`, reference x_before) ends or does not end at the transition's end state: another
    transition's trajectory in this one's slot would make the reference jump. Angles of the
    pendulums modulo 2 pi (the controller wraps them); theta and the rates as they are."""

    def off(a: np.ndarray, b: np.ndarray) -> float:
        d = np.asarray(a[:NE], float) - np.asarray(b[:NE], float)
        d[1:3] = wrap_angle(d[1:3])
        return float(np.abs(d).max())

    def fmt(x) -> str:
        return "(" + ", ".join(f"{v:.3f}" for v in x[:3]) + ")"

    x = np.asarray(traj.x)
    for what, knot, want, where in (
        ("starts", x[0], x_before, f"{before} ends"),
        ("ends", x[-1], tr.xT, f"transition {tr.number} ({tr.start.name} -> {tr.end.name}) ends"),
    ):
        if not off(knot, want) <= REFERENCE_TOL:
            raise ScheduleError(
                f"transition {tr.number}: its trajectory {what} at (theta, alpha, beta) = "
                f"{fmt(knot)} rad but {where} at {fmt(want)} rad (another transition's "
                "trajectory?); refusing to fly it"
            )


def _lead(traj: Trajectory, t: np.ndarray, lag: float, dt: float) -> np.ndarray:
    """u*(t) + lag du*/dt (central differences over one sample, inside the transition)."""
    u = traj.input(t)
    if lag == 0.0:
        return u
    a, b = np.maximum(t - dt / 2, 0.0), np.minimum(t + dt / 2, traj.T)
    return u + lag * (traj.input(b) - traj.input(a)) / (b - a)


def _steady_prior(Ad: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    return solve_discrete_are(Ad.T, C.T, W, V)
