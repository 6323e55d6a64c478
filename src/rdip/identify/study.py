"""Accuracy study behind docs/identification.md: `python -m rdip.identify.study` prints the table.

Recordings of a rig with known parameters (TRUE, deliberately not the paper's values) are made by
the simulated rig (quantised encoders, optional Gaussian noise) and identified back from the
paper's values as the prior; the table lists the errors and the reported standard errors.
"""

from __future__ import annotations

import math

import numpy as np

from rdip.core.params import Params
from rdip.identify.estimate import arm_input_from_commands, arm_input_from_recording, identify
from rdip.identify.experiments import chirp, free_decay
from rdip.identify.reduced import DOUBLE, SINGLE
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


if __name__ == "__main__":
    print(accuracy_table())
