"""Coulomb friction beside the viscous one: estimated where the record tells them apart.

Both take energy out of a swing, viscous friction c w in proportion to the rate, Coulomb
friction fc tanh(w / w_eps) (rdip.core.model) at a constant torque: a free decay's amplitude
envelope falls exponentially under the first and linearly under the second. Over a record in
which the amplitude hardly changes the two envelopes are the same line and only the total loss
is seen; a long decay from a large deflection bends them apart (docs/reference/identification.md#coulomb-friction).

`identify_with_coulomb` fits `free` plus the Coulomb fields; it keeps that fit when the record
SEPARATES the two frictions of each joint: each of c w_rms and fc known to within REL_SE_WARN
(10 %) of the joint's friction torque tau = c w_rms + fc at its RMS rate w_rms over the record
(a symmetric test, valid also when either is 0). Otherwise it fits `free` alone, the Coulomb
field kept at its prior, and a statement says why, with the standard errors the joint fit had:
the viscous estimate then carries whatever Coulomb loss the rig has.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rdip.core.params import Params
from rdip.identify import estimate as E  # E.identify looked up at call time (tests replace it)
from rdip.identify.estimate import REL_SE_WARN, ArmInput, Estimate
from rdip.identify.recording import Recording
from rdip.identify.reduced import ReducedModel


def identify_with_coulomb(
    rec: Recording,
    model: ReducedModel,
    prior: Params,
    free: tuple[str, ...],
    coulomb: tuple[str, ...],
    arm: ArmInput,
    **kwargs,
) -> Estimate:
    """`identify(rec, model, prior, free + coulomb, arm)` where the record separates each
    Coulomb field ('fc1', 'fc2') from its joint's viscous one, else `identify(..., free, ...)`
    with the reason among the statements (module docstring). `kwargs` go to `identify`."""
    joint = E.identify(rec, model, prior, tuple(free) + tuple(coulomb), arm, **kwargs)
    reasons = [r for r in (_inseparable(joint, fc, prior) for fc in coulomb) if r]
    if joint.identifiable and not reasons:
        return joint
    if not joint.identifiable:
        reasons = [f"{', '.join(coulomb)} not estimated: {joint.statements[0]}"]
    alone = E.identify(rec, model, prior, tuple(free), arm, **kwargs)
    return dataclasses.replace(alone, statements=(*alone.statements, *reasons))


def rms_rate(est: Estimate, joint: str) -> float:
    """RMS rate [rad/s] of joint '1' (alpha) or '2' (the relative beta) over the fitted
    record, from the simulated angles."""
    y = est.simulated[:, est.outputs.index(("alpha", "beta")[int(joint) - 1])]
    return float(np.sqrt(np.mean(np.gradient(y, est.t) ** 2)))


def _inseparable(est: Estimate, fc: str, prior: Params) -> str | None:
    """Why `est` does not separate Coulomb field `fc` from its joint's viscous friction, or
    None when it does."""
    k = fc[-1]
    w = rms_rate(est, k)
    c_name = f"c{k}"
    c, se_c = (est.value(c_name), est.std_error(c_name)) if c_name in est.names else (0.0, 0.0)
    f, se_f = est.value(fc), est.std_error(fc)
    tau = max(c, 0.0) * w + max(f, 0.0)
    shares = np.array([se_c * w, se_f]) / tau if tau > 0 else np.array([np.inf, np.inf])
    if np.all(shares <= REL_SE_WARN):
        return None
    r = est.correlation[est.names.index(c_name), est.names.index(fc)] if c_name in est.names else 0
    return (
        f"{fc} not estimated (kept at {getattr(prior, fc):g} N m): this record does not tell "
        f"Coulomb from viscous friction apart; fitted together, {c_name} w and {fc} have "
        f"standard errors of {100 * shares[0]:.3g} % and {100 * shares[1]:.3g} % of the "
        f"joint's friction torque {c_name} w + {fc} = {tau:.3g} N m at its RMS rate "
        f"w = {w:.3g} rad/s (correlation {r:+.3f}; at most {100 * REL_SE_WARN:g} % separates "
        f"them), so {c_name} carries any Coulomb loss; a longer free decay from a larger "
        "deflection separates them (docs/reference/identification.md#coulomb-friction)"
    )
