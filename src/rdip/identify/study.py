"""Accuracy study behind docs/reference/identification.md: `python -m rdip.identify.study` prints the table
(`python -m rdip.identify.study coulomb`: the Coulomb friction table).

Recordings of a rig with known parameters (TRUE, deliberately not the paper's values) are made by
the simulated rig (quantised encoders, optional Gaussian noise) and identified back from the
paper's values as the prior; the table lists the errors and the reported standard errors. The
Coulomb table identifies free decays of a rig with the rig profile's Coulomb friction (or none)
the way `rdip identify` does by default (Ixx, c, and fc where the record separates it:
rdip.identify.coulomb).
"""

from __future__ import annotations

import math

import numpy as np

from rdip.core.params import Params
from rdip.identify.coulomb import identify_with_coulomb
from rdip.identify.estimate import arm_input_from_commands, arm_input_from_recording, identify
from rdip.identify.experiments import chirp, free_decay
from rdip.identify.reduced import COULOMB_FREE, DEFAULT_FREE, DOUBLE, SINGLE
from rdip.identify.synthetic import synthesise

TRUE = Params().replace(Ixx1=1.1e-3, c1=3.0e-6, Ixx2=9.3e-4, c2=1.5e-6)


def _case(pendulum: int, length: float, kind: str, source: str, noise: float, seed: int):
    rng = np.random.default_rng(seed)
    if kind == "free decay":
        exc = free_decay(length)
        a0, b0 = (-math.pi + 0.4, 0.0) if pendulum == 1 else (-math.pi + 0.3, 0.4)
    else:
        settle = min(5.0, length / 4)
        exc = chirp(0.04, 0.5, 2.0 if pendulum == 1 else 3.0, length - settle, settle=settle)
        a0, b0 = -math.pi, 0.0
    rec = synthesise(TRUE, exc, a0, b0, rng=rng, noise_std=noise, single=pendulum == 1)
    if source == "commands":
        arm = arm_input_from_commands(rec, exc.t, exc.u)
    else:
        arm = arm_input_from_recording(rec)
    if pendulum == 1:
        free, model, prior = ("Ixx1", "c1"), SINGLE, Params()
    else:
        free, model = ("Ixx2", "c2"), DOUBLE
        prior = TRUE.replace(Ixx2=Params().Ixx2, c2=Params().c2)
    est = identify(rec, model, prior, free, arm)
    truth = [getattr(TRUE, n) for n in free]
    err = [100 * (est.value(n) / v - 1) for n, v in zip(free, truth, strict=True)]
    se = [100 * est.std_error(n) / v for n, v in zip(free, truth, strict=True)]
    return err, se, est


CASES = [
    (1, 5.0, "free decay", "theta", 0.0),
    (1, 10.0, "free decay", "theta", 0.0),
    (1, 20.0, "free decay", "theta", 0.0),
    (1, 20.0, "free decay", "theta", 1e-3),
    (1, 10.0, "chirp", "commands", 0.0),
    (1, 20.0, "chirp", "commands", 0.0),
    (1, 20.0, "chirp", "commands", 3e-4),
    (1, 20.0, "chirp", "theta", 0.0),
    (1, 20.0, "chirp", "theta", 3e-4),
    (2, 10.0, "free decay", "theta", 0.0),
    (2, 20.0, "free decay", "theta", 1e-4),
    (2, 20.0, "chirp", "commands", 1e-4),
]


def accuracy_table(cases=CASES, seed: int = 1) -> str:
    lines = [
        "| pendulum | record [s] | excitation | arm input | noise [mrad] | Ixx error [%] "
        "| Ixx s.e. [%] | c error [%] | c s.e. [%] | fit RMS [mrad] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for pendulum, length, kind, source, noise in cases:
        err, se, est = _case(pendulum, length, kind, source, noise, seed)
        rms = "/".join(f"{1e3 * v:.2f}" for v in est.rms.values())
        lines.append(
            f"| {pendulum} | {length:g} | {kind} | {source} | {1e3 * noise:g} | {err[0]:+.4f} "
            f"| {se[0]:.4f} | {err[1]:+.2f} | {se[1]:.2f} | {rms} |"
        )
    return "\n".join(lines)


# (pendulum, record [s], deflection(s) from hanging [rad], noise [rad], plant, Coulomb friction
# of the true rig: "rig" (rdip.rig.plant.RIG_COULOMB) or "none")
COULOMB_CASES = [
    (1, 20.0, (0.4, 0.0), 0.0, "builtin", "rig"),
    (1, 60.0, (0.4, 0.0), 0.0, "builtin", "rig"),
    (1, 60.0, (1.5, 0.0), 0.0, "builtin", "rig"),
    (1, 60.0, (1.5, 0.0), 0.0, "builtin", "none"),
    (1, 60.0, (1.5, 0.0), 1e-3, "builtin", "rig"),
    (1, 60.0, (1.5, 0.0), 0.0, "mujoco", "rig"),
    (2, 60.0, (0.3, 0.4), 1e-4, "builtin", "rig"),
]


def _coulomb_case(pendulum, length, deflection, noise, plant, friction, seed):
    from rdip.rig.plant import RIG_COULOMB

    fc = RIG_COULOMB if friction == "rig" else (0.0, 0.0)
    true = TRUE.replace(fc1=fc[0], fc2=fc[1])
    a0, b0 = (-math.pi + deflection[0], deflection[1])
    rng = np.random.default_rng(seed)
    rec = synthesise(
        true, free_decay(length), a0, b0, rng=rng, noise_std=noise, single=pendulum == 1,
        plant=plant,
    )  # fmt: skip
    if pendulum == 1:
        model, prior = SINGLE, Params()
    else:
        model, prior = DOUBLE, true.replace(Ixx2=Params().Ixx2, c2=Params().c2, fc2=0.0)
    free, coulomb = DEFAULT_FREE[pendulum], COULOMB_FREE[pendulum]
    est = identify_with_coulomb(rec, model, prior, free, coulomb, arm_input_from_recording(rec))
    return true, prior, est, coulomb[0], free[1]


def coulomb_table(cases=COULOMB_CASES, seed: int = 1) -> str:
    lines = [
        "| pendulum | record [s] | from [rad] | noise [mrad] | plant | true fc [N m] "
        "| fc estimate [N m] | fc s.e. [N m] | c error [%] | c s.e. [%] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        pendulum, length, deflection, noise, plant, _ = case
        true, prior, est, fc, c = _coulomb_case(*case, seed)
        if fc in est.names:
            fc_text = f"{est.value(fc):.4g} | {est.std_error(fc):.2g}"
        else:
            fc_text = f"not estimated (kept at {getattr(prior, fc):g}) | -"
        frm = ", ".join(f"{v:g}" for v in deflection[:pendulum])
        c_err = 100 * (est.value(c) / getattr(true, c) - 1)
        c_se = 100 * est.std_error(c) / getattr(true, c)
        lines.append(
            f"| {pendulum} | {length:g} | {frm} | {1e3 * noise:g} | {plant} "
            f"| {getattr(true, fc):g} | {fc_text} | {c_err:+.2f} | {c_se:.2f} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(coulomb_table() if sys.argv[1:] == ["coulomb"] else accuracy_table())
