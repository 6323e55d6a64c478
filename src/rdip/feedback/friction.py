"""Coulomb friction in the second pendulum joint: estimated in the holds and compensated.

Why (docs/reference/feedback.md#coulomb-friction-in-the-holds): a Coulomb friction in joint 2 drives the
EP3 hold (both pendulums up) into a relay-like limit cycle whose amplitude grows in proportion
to the friction (alpha +-0.09 rad at 0.7 % of the pendulum's gravity torque); no weight of the
linear hold removes it. The arm cannot apply a torque at joint 2, but the hold can cancel the
friction's effect along its own cost: for a torque tau at joint 2 the pendulum rates accelerate
by E tau (E = -M^-1 (0, 1), the mass matrix at the equilibrium), and the arm acceleration that
best offsets B u + E tau in the hold's Riccati metric P is u = -(B'PE / B'PB) tau.

The friction's size is not known to the design; the controller estimates it from the Kalman
filter's corrections of the pendulum rates. Friction the model lacks shows as a correction of
E tau dt per sample, tau = fc sign(beta_dot): so while |beta_dot| > FRICTION_GATE,

    fc_inst = (E . corr) / (|E|^2 dt) * sign(beta_dot),    fc <- max(0, (1 - FRICTION_FORGET) fc
                                                                      + FRICTION_FORGET fc_inst)

(a forgetting average over ~1 / FRICTION_FORGET samples), and the hold adds

    u_c = -scale (B'PE / B'PB) fc sat(beta_dot / FRICTION_WIDTH)

to its law, `scale` the design's `[hold] coulomb_compensation`. Both run in the holds only:
along a transition the rate corrections also carry the parameter errors the adaptive estimate
is there for. The estimate lives as long as the controller (the rig's friction does not change
between phases). The same arithmetic, in the same order, runs in rdip_controller.c.
"""

from __future__ import annotations

import numpy as np

from rdip.core.model import mass_matrix_form
from rdip.core.params import Params

# |beta_dot| [rad/s] above which a sample's correction counts: the sign of a rate this small
# is the encoder noise's as much as the joint's (the limit cycle's rates reach 0.4 rad/s).
FRICTION_GATE = 0.03
# The estimate's forgetting factor per sample: an average over ~330 samples (a third of a second,
# half the limit cycle's period), long enough to average the quantised encoders' corrections.
FRICTION_FORGET = 0.003
# [rad/s]: the compensation follows sign(beta_dot) above this rate and fades linearly below it,
# so that a joint at rest is not pushed by the estimate of a rate the encoders cannot resolve.
FRICTION_WIDTH = 0.05


def hold_friction_terms(
    hold, params: Params, scale: float, dt: float
) -> tuple[float, float, float]:
    """(a_alpha, a_beta, gain) of a hold (rdip.feedback.hold.HoldGains): fc_inst =
    (a_alpha corr_alpha_dot + a_beta corr_beta_dot) sign(beta_dot) [N m], a = E / (|E|^2 dt);
    the compensation u_c = gain fc sat(beta_dot / FRICTION_WIDTH) [rad/s^2 per N m],
    gain = -scale B'PE / B'PB. `scale` > 0."""
    M, _, _ = mass_matrix_form(hold.equilibrium.state, params)
    e = -np.linalg.solve(np.asarray(M, float).reshape(2, 2), np.array([0.0, 1.0]))
    E = np.zeros(hold.A.shape[0])
    E[4:6] = e
    B = np.asarray(hold.B, float).ravel()
    P = np.asarray(hold.P_c, float)
    gain = -scale * float(B @ P @ E) / float(B @ P @ B)
    a = e / (float(e @ e) * dt)
    return float(a[0]), float(a[1]), gain


def friction_update(fc: float, terms, corr_alpha_dot: float, corr_beta_dot: float, beta_dot: float):
    """The estimate [N m] after one hold sample: `corr_*` the Kalman corrections of the rates
    [rad/s] this sample, `beta_dot` the corrected estimate of the joint's rate [rad/s]."""
    if beta_dot > FRICTION_GATE:
        inst = terms[0] * corr_alpha_dot + terms[1] * corr_beta_dot
    elif beta_dot < -FRICTION_GATE:
        inst = -(terms[0] * corr_alpha_dot + terms[1] * corr_beta_dot)
    else:
        return fc
    fc = (1.0 - FRICTION_FORGET) * fc + FRICTION_FORGET * inst
    return fc if fc > 0.0 else 0.0


def friction_command(fc: float, terms, beta_dot: float) -> float:
    """The compensation [rad/s^2] the hold adds to its law for the estimate `fc` [N m]."""
    s = beta_dot / FRICTION_WIDTH
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    return terms[2] * fc * s
