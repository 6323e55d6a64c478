"""The experiment's schedule as precomputed 1 kHz phase tables (docs/reference/feedback.md).

The tour flies the catalogue in order, one transition per cycle: hold the first start until
`FIRST_START` (5 s), transition 1, hold its end until the next cycle starts (`CYCLE` = 5 s
later), ..., and hold the last end for one more cycle; the paper's 12 transitions make a 65 s
tour (`tour_duration`). Each phase tiles a range of integer steps [start, start + n) and carries,
for every local step j, the reference x*_j, u*_j, the discrete LQ gain K_j, the ZOH model
(A_d,j, B_d,j) of the interval j -> j+1, and the Kalman update gain L_j (rdip.feedback.estimator).
Everything a real-time target needs is in these tables; the runtime (rdip.feedback.controller)
only indexes and multiplies. What the design chooses beyond the gains arrives as one
`ScheduleOptions` (made from a design by rdip.design.apply.schedule_options).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rdip.core.equilibria import Equilibrium, wrap_angle
from rdip.core.errors import RdipError
from rdip.core.hardware import SAMPLE_PERIOD
from rdip.core.model import NX
from rdip.core.params import Params
from rdip.feedback.adaptive import AdaptiveSettings, AdaptiveTables, adaptive_tables
from rdip.feedback.discretize import zoh
from rdip.feedback.estimator import (
    NE,
    W_RATES,
    hold_filter,
    measurement_noise,
    process_noise,
    steady_prior,
    tracking_kalman,
)
from rdip.feedback.friction import hold_friction_terms
from rdip.feedback.hold import HoldGains, hold_gains
from rdip.feedback.tracking import TrackingGains, discrete_tracking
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


@dataclass(frozen=True)
class ScheduleOptions:
    """What a design chooses for the controller beyond its LQ gains (the paper's choices by
    default). `rate_noise` (3,) [rad/s]: the estimator's process noise on the rates;
    `command_limit`: the |u| clip as a multiple of each transition's u limit; `drive_limit`
    [rad/s^2] (> 0): no phase's limit exceeds what the drive delivers, whatever
    `command_limit` asks (the supervisor brakes at the phase's limit and checks the drive
    against the commands, so a limit beyond the drive's would be a promise it cannot keep);
    `drive_lag` [s]: the transitions' feedforward leads the drive's first-order lag,
    u* + drive_lag du*/dt, so that the acceleration the drive delivers is u* to first order;
    `latency_max` [s] (> 0): the controller estimates a command latency beyond its known
    delay, up to this, and predicts over it (rdip.feedback.latency); `coulomb_compensation`
    (> 0): the holds estimate a Coulomb friction in joint 2 and compensate this multiple of
    it (rdip.feedback.friction); `adaptive`: estimate and compensate parameter errors along
    the transitions (rdip.feedback.adaptive; None: not adaptive)."""

    rate_noise: tuple[float, float, float] = tuple(float(w) for w in W_RATES)
    command_limit: float = 1.0
    drive_limit: float = 0.0
    drive_lag: float = 0.0
    latency_max: float = 0.0
    coulomb_compensation: float = 0.0
    adaptive: AdaptiveSettings | None = None

    def u_limit(self, u_max: float) -> float:
        """The controller's |u| clip [rad/s^2] for a phase whose catalogue limit is `u_max`."""
        return command_ceiling(u_max, self.command_limit, self.drive_limit)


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


def _hold_phase(ep, x_ref, start, n, hold, V, W, u_max, theta_max, friction=None, K=None):
    Ad, Bd, L = hold_filter(hold, V, W)
    K = hold.K_d if K is None else K
    return Phase(
        "hold", start, n, ep, None, x_ref[None, :], np.zeros(1), K, Ad[None], Bd[:, 0][None],
        L[None], u_max, theta_max, None, friction,
    )  # fmt: skip


def hold_schedule(
    hold: HoldGains,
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


def command_ceiling(u_max: float, command_limit: float, drive_limit: float = 0.0) -> float:
    """The controller's |u| clip [rad/s^2] for a phase whose catalogue limit is `u_max`:
    `command_limit` times it, capped at `drive_limit` when that is > 0 (what the drive delivers)."""
    u = command_limit * u_max
    return min(u, drive_limit) if drive_limit > 0 else u


def build_schedule(
    catalogue: Catalogue,
    trajectories: dict[int, Trajectory],
    params: Params,
    tracking: dict[int, TrackingGains] | None = None,
    holds: dict[str, HoldGains] | None = None,
    options: ScheduleOptions = ScheduleOptions(),
    quantised: bool = True,
    noise_std: float = 0.0,
    first_start: float = FIRST_START,
    cycle: float = CYCLE,
    dt: float = SAMPLE_PERIOD,
) -> Schedule:
    """Phases for the whole tour; `trajectories[number]` is each transition's knot trajectory
    (its transcription-consistent interpolant feeds the gain design). `tracking`: the
    transitions' precomputed TrackingGains by number (else the discrete recursion runs here
    with the paper's weights); `holds`: HoldGains by equilibrium name (else the paper's hold);
    `options`: the design's choices beyond the gains (ScheduleOptions); `quantised` /
    `noise_std` [rad]: what the estimator's measurement noise assumes."""
    V, W = measurement_noise(quantised, noise_std), process_noise(options.rate_noise)
    holds = dict(holds or {})
    tracking = tracking or {}
    adaptive = options.adaptive if options.adaptive and options.adaptive.n_dir > 0 else None

    def hold_of(ep):
        if ep.name not in holds:
            holds[ep.name] = hold_gains(ep, params, dt=dt)
        return holds[ep.name]

    frictions: dict[str, tuple[float, float, float]] = {}

    def friction_of(ep):
        """The hold's friction terms at `ep` (once per equilibrium), or None when off."""
        if not options.coulomb_compensation > 0:
            return None
        if ep.name not in frictions:
            c = options.coulomb_compensation
            frictions[ep.name] = hold_friction_terms(hold_of(ep), params, c, dt)
        return frictions[ep.name]

    def gains_of(tr):
        """(t, K, Ad, Bd) of `tr`: the given gains, else the paper's recursion."""
        if tr.number in tracking:
            g = tracking[tr.number]
            return g.t, g.K_d, g.Ad, g.Bd
        return discrete_tracking(trajectories[tr.number], params, hold_of(tr.end).P_d, dt)[:4]

    def hold_phase(ep, x_ref, start, n, theta_max, u_max):
        h = hold_of(ep)
        return _hold_phase(ep, x_ref, start, n, h, V, W, u_max, theta_max, friction_of(ep))

    trs: list[Transition] = list(catalogue)
    n_total = int(round(tour_duration(len(trs), first_start, cycle) / dt))
    phases = []
    k = 0
    x_hold = trs[0].x0.copy()
    ep = trs[0].start
    u_max = options.u_limit(trs[0].limits.u_max)
    for i, tr in enumerate(trs):
        k_start = int(round((first_start + cycle * i) / dt))
        phases.append(hold_phase(ep, x_hold, k, k_start - k, tr.limits.theta_max, u_max))
        traj = trajectories[tr.number]
        check_reference(tr, traj, x_hold, phases[-1].label)
        t, K, Ad, Bd = gains_of(tr)
        n = K.shape[0]
        Ad_h, _ = zoh(hold_of(tr.start).A, hold_of(tr.start).B, dt)
        S0 = steady_prior(Ad_h[:NE, :NE], W, V)
        ad = None
        if adaptive is not None:
            ad = adaptive_tables(
                traj, params, K, Ad, Bd, adaptive.Q, adaptive.R,
                adaptive.terminal_scale * hold_of(tr.end).P_d, process_noise(adaptive.rate_noise),
                V, S0, adaptive.n_dir, adaptive.level, dt, adaptive.bound,
            )  # fmt: skip
            L = np.ascontiguousarray(ad.L[:, :NE, :])
        else:
            L = tracking_kalman(Ad[:, :NE, :NE], W, V, S0)
        u_tr = options.u_limit(tr.limits.u_max)
        phases.append(
            Phase(
                "transition",
                k_start,
                n,
                tr.end,
                tr.number,
                traj.state(t),
                _lead(traj, t, options.drive_lag, dt),
                K,
                Ad,
                Bd,
                L,
                u_tr,
                tr.limits.theta_max,
                ad,
            )
        )
        k = k_start + n
        ep, x_hold, u_max = tr.end, tr.xT.copy(), u_tr
    phases.append(hold_phase(ep, x_hold, k, n_total - k, trs[-1].limits.theta_max, u_max))
    index = np.empty(n_total, dtype=np.int32)
    for i, ph in enumerate(phases):
        index[ph.start : ph.start + ph.n] = i
    n_lat = int(round(options.latency_max / dt))
    offset = int(round(options.drive_lag / dt)) if n_lat else 0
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
