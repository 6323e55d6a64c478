"""Output-error nonlinear least squares: fit a reduced model's free parameters to recorded angles.

Given a recording, the known arm input and a prior parameter set (with the measured masses and
CoM distances already in it), find the free parameters p_f and the initial pendulum angles and
rates q0 that minimise

    sum_k sum_j ((y_j(t_k; p_f, q0) - y_meas_j(t_k)) / sigma_j)^2

where y = the fitted angles simulated from the recorded initial arm state under the known input
(rdip.identify.simulate) and sigma_j the channel's noise level (first the encoder's quantisation
step / sqrt(12), then the channel's own residual RMS from the first fit). SciPy `least_squares`
(trust-region reflective, bounds: inertias > 0, frictions >= 0) with the exact Jacobian from the
forward sensitivities. The horizon grows from about one second to the whole record (doubling),
so the fit locks onto the oscillation phase before it sees the long record.

Uncertainty: cov = s^2 (J'J)^-1 at the solution (s^2 the weighted residual variance), standard
errors and correlations from it; z1, z2 by the delta method. These assume white measurement
noise and a correct model; an unmodelled effect (e.g. Coulomb friction left out of `free`) makes
them optimistic. A Coulomb friction within two standard errors of 0 is stated as such (no
Coulomb friction detected) rather than as poorly excited; whether a record separates Coulomb
from viscous friction at all is rdip.identify.coulomb's question.
Identifiability: the singular values of the column-normalised Jacobian; a ratio below
RANK_TOL means the data determine only a combination of parameters (named in the statement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from rdip.core.errors import ParamsError, RdipError
from rdip.core.params import Params
from rdip.identify.recording import Recording, arm_motion_from_theta
from rdip.identify.reduced import SINGLE, ReducedModel, single_pendulum_coefficients
from rdip.identify.simulate import Rollout

RANK_TOL = 1e-7  # smallest / largest singular value below this: rank deficient
COND_WARN = 1e3  # condition number above this: badly conditioned
REL_SE_WARN = 0.10  # relative standard error above this: parameter poorly excited
CORR_WARN = 0.98
INVALID = "the estimates do not form a valid parameter set"  # how that statement starts
_INDEX = Params.index()
_KIND = {n: f.metadata["kind"] for n, f in Params.__dataclass_fields__.items()}
# The unit a free parameter is scaled by when its prior is 0: the size of a lab rig's friction.
_ZERO_SCALE = {"damping": 1e-6, "coulomb": 1e-5}  # N m s/rad, N m


# The fields of each pendulum (g aside) whose estimate reports its z1, z2.
_OWN = {"1": ("M1", "Ixx1", "l1", "c1", "fc1"), "2": ("M2", "Ixx2", "l2", "c2", "fc2")}


class IdentificationError(RdipError):
    """The data or the set-up cannot give the requested estimate."""


@dataclass(frozen=True)
class ArmInput:
    """The known arm motion. u_a, u_b (K-1,) [rad/s^2]: input at the start and end of each
    sample interval; theta0, theta_dot0 the initial arm state; `source` says where it came from."""

    u_a: np.ndarray
    u_b: np.ndarray
    theta0: float
    theta_dot0: float
    source: str
    differentiated: bool = False  # u is the second derivative of a recorded (noisy) theta


def arm_input_from_recording(rec: Recording) -> ArmInput:
    """u from the recorded theta by Savitzky-Golay differentiation, linear between samples."""
    thd, u = arm_motion_from_theta(rec.t, rec.theta)
    if _arm_still(rec):  # arm at rest (free decay): the angle carries no motion, only noise
        zero = np.zeros(rec.t.size - 1)
        return ArmInput(zero, zero, float(rec.theta[0]), 0.0, "theta (arm at rest: u = 0)")
    return ArmInput(
        u[:-1], u[1:], float(rec.theta[0]), float(thd[0]), "theta (Savitzky-Golay)", True
    )


def _arm_still(rec: Recording) -> bool:
    """The arm did not move: its smoothed angle stays within two encoder counts or within the
    band its own sample-to-sample noise explains."""
    from scipy.signal import savgol_filter

    n = min(201, rec.t.size - 1 if rec.t.size % 2 == 0 else rec.t.size)
    smooth = savgol_filter(rec.theta, n, 2, mode="interp")
    noise = float(np.std(rec.theta - smooth))
    return float(np.ptp(smooth)) <= max(2 * rec.resolution[0], 8 * noise)


def arm_input_from_commands(rec: Recording, t_cmd: np.ndarray, u_cmd: np.ndarray) -> ArmInput:
    """u from a command sequence held per sample (sample k of the record = command k; commands
    past their end are 0). The record's sampling must match the commands'."""
    n = rec.t.size
    dt_cmd = float(np.median(np.diff(t_cmd)))
    if abs(dt_cmd - rec.dt) > 1e-3 * rec.dt:
        raise IdentificationError(
            f"the commands are sampled every {dt_cmd:g} s but the record every {rec.dt:g} s"
        )
    u = np.zeros(n - 1)
    m = min(n - 1, u_cmd.size)
    u[:m] = u_cmd[:m]
    return ArmInput(u, u, float(rec.theta[0]), 0.0, "commands (held per sample)")


@dataclass(frozen=True)
class Estimate:
    """The result of `identify`.

    names: free parameters then free initial states ('alpha0', 'alpha_dot0', ...);
    values, std_errors (n,); correlation (n, n); params: the prior with the estimates in;
    derived: {'z1', 'z2', ... : (value, std error)}; rms: {channel: residual RMS [rad]};
    t (K,), measured, simulated (K, n_out) in rad; singular_values of the normalised Jacobian.
    """

    model: str
    names: tuple[str, ...]
    values: np.ndarray
    std_errors: np.ndarray
    correlation: np.ndarray
    params: Params | None
    derived: dict
    rms: dict
    outputs: tuple[str, ...]
    t: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    singular_values: np.ndarray
    identifiable: bool
    statements: tuple[str, ...]
    nfev: int
    input_source: str

    @property
    def condition(self) -> float:
        s = self.singular_values
        return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def std_error(self, name: str) -> float:
        return float(self.std_errors[self.names.index(name)])


def _initial_rates(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Rates at t[0] from a quadratic fit over the first 30 ms (quantisation-robust)."""
    n = max(5, int(np.searchsorted(t, t[0] + 0.03)))
    return np.array([np.polyfit(t[:n] - t[0], y[:n, j], 2)[1] for j in range(y.shape[1])])


def _frequency_guess(t: np.ndarray, y: np.ndarray) -> float | None:
    """Dominant angular frequency [rad/s] of y from its mean crossings, or None."""
    d = y - np.mean(y)
    s = np.signbit(d)
    cross = np.flatnonzero(s[1:] != s[:-1])
    if cross.size < 4:
        return None
    return float(np.pi * (cross.size - 1) / (t[cross[-1]] - t[cross[0]]))


def _statements(names, values, se, corr, svals, J_rel, nfree) -> tuple[bool, list[str]]:
    """Identifiability statements. svals: singular values of the column-normalised Jacobian
    (rank and condition); J_rel: the Jacobian in relative units (d y / d ln p for parameters),
    whose null space says which parameters move together without changing the record."""
    out = []
    ratio = svals[-1] / svals[0] if svals[0] > 0 else 0.0
    identifiable = ratio > RANK_TOL
    if not identifiable:
        n_null = int(np.sum(svals <= RANK_TOL * svals[0]))
        null = np.linalg.svd(J_rel, full_matrices=False)[2][-n_null:]
        weights = np.linalg.norm(null, axis=0)
        involved = [names[i] for i in np.argsort(-weights) if weights[i] > 0.1]
        out.append(
            f"NOT IDENTIFIABLE: the Jacobian has rank {len(svals) - len(null)} of {len(svals)} "
            f"(singular value ratio {ratio:.1e}); the record determines only combinations of "
            f"{', '.join(involved)}. Fix some of them at measured values (the paper fixes m "
            "and l and estimates Ixx and c)"
        )
    elif 1 / ratio > COND_WARN:
        out.append(
            f"badly conditioned: condition number {1 / ratio:.1e} of the normalised Jacobian; "
            "the estimates are strongly coupled (see the correlations)"
        )
    for i in range(nfree):
        rel = se[i] / abs(values[i]) if values[i] != 0 else np.inf
        if identifiable and _KIND[names[i]] == "coulomb" and abs(values[i]) < 2 * se[i]:
            out.append(
                f"{names[i]} = {values[i]:.2g} +- {se[i]:.2g} N m is consistent with 0 (within "
                "2 standard errors): the record shows no Coulomb friction in that joint"
            )
        elif identifiable and rel > REL_SE_WARN:
            out.append(
                f"{names[i]} is poorly excited by this record: standard error {100 * rel:.0f} % "
                "of its value (record longer, start from a larger deflection, or excite the arm)"
            )
    for i in range(nfree):
        for j in range(i + 1, nfree):
            if identifiable and abs(corr[i, j]) > CORR_WARN:
                out.append(f"{names[i]} and {names[j]} are correlated ({corr[i, j]:+.3f})")
    return identifiable, out


def identify(
    rec: Recording,
    model: ReducedModel,
    prior: Params,
    free: tuple[str, ...],
    arm: ArmInput,
    substeps: int = 2,
    first_horizon: float = 1.0,
) -> Estimate:
    """Fit `free` (Params field names) and the initial pendulum state of `model` to `rec`.

    `prior` supplies every fixed value and the starting guess of the free ones (for the single
    pendulum with Ixx1 free, the guess comes from the oscillation frequency instead).
    """
    unknown = [n for n in free if n not in _INDEX]
    if unknown:
        raise IdentificationError(f"unknown parameter(s) to estimate: {', '.join(unknown)}")
    if not free:
        raise IdentificationError("nothing to estimate")
    y = rec.angles(model.outputs)
    t = rec.t
    p0 = prior.vector()
    guess = {n: float(getattr(prior, n)) for n in free}
    if model is SINGLE and "Ixx1" in free:
        w = _frequency_guess(t, y[:, 0])
        if w is not None:
            m, l, g = prior.M1, prior.l1, prior.g
            ixx = m * g * l / w**2 - m * l**2
            guess["Ixx1"] = ixx if ixx > 0.05 * m * l**2 else guess["Ixx1"]
    scale = np.ones_like(p0)
    for n in free:
        scale[_INDEX[n]] = abs(guess[n]) if guess[n] != 0 else _ZERO_SCALE.get(_KIND[n], 1.0)
    free_params = tuple(_INDEX[n] for n in free)
    free_states = tuple(model.angle_index) + tuple(model.rate_index)
    rollout = Rollout(model, free_params, free_states, substeps)
    x_base = model.initial_state(arm.theta0, arm.theta_dot0, y[0], np.zeros(len(model.outputs)))
    z = np.concatenate([[guess[n] / scale[_INDEX[n]] for n in free], y[0], _initial_rates(t, y)])
    lower = np.full(z.size, -np.inf)
    for k, n in enumerate(free):
        if _KIND[n] in ("inertia", "mass", "length", "gravity"):
            lower[k] = 1e-6
        elif _KIND[n] in ("damping", "coulomb"):
            lower[k] = 0.0
    z = np.maximum(z, lower + 1e-12 * (lower > -np.inf))
    sigma = np.array([rec.resolution[("theta", "alpha", "beta").index(o)] for o in model.outputs])
    sigma = sigma / np.sqrt(12)
    nout = len(model.outputs)

    def pieces(z, n):
        X, S = rollout.run(z, p0, scale, x_base, t[:n], arm.u_a[: n - 1], arm.u_b[: n - 1])
        idx = list(model.angle_index)
        return X[:, idx], S[:, idx, :]

    nfev = 0
    n_total = t.size
    n = min(n_total, max(50, int(np.searchsorted(t, first_horizon))))
    horizons = []
    while n < n_total:
        horizons.append(n)
        n *= 2
    horizons.append(n_total)
    passes = [(h, False) for h in horizons] + [(n_total, True)]
    for n, reweight in passes:
        if reweight:
            Ysim, _ = pieces(z, n_total)
            rms = np.sqrt(np.mean((Ysim - y) ** 2, axis=0))
            sigma = np.maximum(rms, 1e-3 * sigma)
        cache = {}

        def run(z, n=n, cache=cache):
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                cache[key] = pieces(z, n)
            return cache[key]

        def fun(z, n=n, sigma=sigma, run=run):
            Y, _ = run(z)
            return ((Y - y[:n]) / sigma).ravel()

        def jac(z, n=n, sigma=sigma, run=run):
            _, S = run(z)
            return (S / sigma[None, :, None]).reshape(n * nout, z.size)

        sol = least_squares(
            fun,
            z,
            jac=jac,
            bounds=(lower, np.full(z.size, np.inf)),
            method="trf",
            x_scale="jac",
            xtol=1e-12,
            ftol=1e-12,
            gtol=1e-10,
            max_nfev=200,
        )
        z, nfev = sol.x, nfev + sol.nfev

    r = sol.fun
    J = sol.jac
    dof = max(r.size - z.size, 1)
    s2 = float(r @ r) / dof
    colnorm = np.linalg.norm(J, axis=0)
    colnorm[colnorm == 0] = 1.0
    _, svals, Vt = np.linalg.svd(J / colnorm, full_matrices=False)
    inv_s2 = np.where(svals > RANK_TOL * svals[0], 1 / svals**2, 0.0)
    cov_n = (Vt.T * inv_s2) @ Vt
    cov = s2 * cov_n / np.outer(colnorm, colnorm)
    nfp = len(free)
    phys_scale = np.concatenate([scale[list(free_params)], np.ones(z.size - nfp)])
    values = z * phys_scale
    cov = cov * np.outer(phys_scale, phys_scale)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr = np.nan_to_num(corr)
    state_names = tuple(f"{o}0" for o in model.outputs) + tuple(f"{o}_dot0" for o in model.outputs)
    names = tuple(free) + state_names
    rel = np.where(values != 0, np.abs(values), 1.0)
    rel[nfp:] = 1.0
    J_rel = J / phys_scale * rel
    identifiable, statements = _statements(names, values, se, corr, svals, J_rel, nfp)

    if arm.differentiated and any(_KIND[n] in ("damping", "coulomb") for n in free):
        statements.append(
            "the arm moves and its acceleration was differentiated from the recorded theta: "
            "the light friction is sensitive to errors of that input (a few % in "
            "docs/reference/identification.md); for c prefer a free decay or --input COMMANDS"
        )
    p_hat = p0.copy()
    p_hat[list(free_params)] = values[:nfp]
    try:
        params = Params.from_vector(p_hat)
    except ParamsError as e:
        params = None
        statements.append(
            f"{INVALID} with the fixed values: {e}. "
            "Check the fixed inertias (e.g. from CAD) against the estimated ones"
        )
    derived = _derived(model, p_hat, free_params, cov[:nfp, :nfp])
    Ysim, _ = pieces(z, n_total)
    rms = {
        o: float(np.sqrt(np.mean((Ysim[:, j] - y[:, j]) ** 2))) for j, o in enumerate(model.outputs)
    }
    return Estimate(
        model=model.name,
        names=names,
        values=values,
        std_errors=se,
        correlation=corr,
        params=params,
        derived=derived,
        rms=rms,
        outputs=model.outputs,
        t=t,
        measured=y,
        simulated=Ysim,
        singular_values=svals,
        identifiable=identifiable,
        statements=tuple(statements),
        nfev=nfev,
        input_source=arm.source,
    )


def pendulum_invariants(p: np.ndarray, model_name: str) -> dict[str, float]:
    """The identifiable combinations of eq. 4: z1, z2 of pendulum 1 (single) or of both
    pendulums (double; pendulum 2's z1_2 = h7/h6, z2_2 = c2/h6 are its own eq. 4 values)."""
    from rdip.core.model import h_terms

    c = single_pendulum_coefficients(p)
    out = {"z1_1": c["z1"], "z2_1": c["z2"]}
    if model_name == "double":
        h = h_terms(p)
        out["z1_2"] = float(h["h7"]) / float(h["h6"])
        out["z2_2"] = float(h["c2"]) / float(h["h6"])
    return out


def _derived(model, p_hat, free_params, cov) -> dict:
    names = Params.names()
    touched = {k for i in free_params for k in ("1", "2") if names[i] in _OWN[k]}
    base = {k: v for k, v in pendulum_invariants(p_hat, model.name).items() if k[-1] in touched}
    grads = {k: np.zeros(len(free_params)) for k in base}
    for j, i in enumerate(free_params):
        step = 1e-6 * max(abs(p_hat[i]), 1e-9)
        q = p_hat.copy()
        q[i] += step
        moved = pendulum_invariants(q, model.name)
        moved = {k: moved[k] for k in base}
        for k in base:
            grads[k][j] = (moved[k] - base[k]) / step
    return {k: (base[k], float(np.sqrt(max(grads[k] @ cov @ grads[k], 0.0)))) for k in base}
