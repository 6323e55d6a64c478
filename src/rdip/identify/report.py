"""Text and provenance of an identification: the table printed by `rdip identify` and the
[provenance] table written into the parameter file."""

from __future__ import annotations

import datetime

import numpy as np

from rdip.core.textable import format_table
from rdip.identify.estimate import Estimate

_UNITS = {"alpha0": "rad", "beta0": "rad", "alpha_dot0": "rad/s", "beta_dot0": "rad/s"}


def _unit(name: str) -> str:
    from rdip.core.params import Params

    units = {n: u for n, u, _ in Params.fields()}
    return units.get(name, _UNITS.get(name, ""))


def estimate_table(est: Estimate, prior: dict[str, float] | None = None) -> str:
    """Estimates with standard errors (absolute and relative), units, and the prior values."""
    rows = []
    for n, v, s in zip(est.names, est.values, est.std_errors, strict=True):
        rel = f"{100 * s / abs(v):.3g} %" if v != 0 else "-"
        before = f"{prior[n]:.6g}" if prior and n in prior else ""
        rows.append((n, f"{v:.6g}", f"{s:.2g}", rel, _unit(n), before))
    for k, (v, s) in est.derived.items():
        unit = "1/s^2" if k.startswith("z1") else "1/s"
        rel = f"{100 * s / abs(v):.3g} %" if v != 0 else "-"
        rows.append((k, f"{v:.6g}", f"{s:.2g}", rel, unit, ""))
    return format_table(
        ("quantity", "estimate", "std error", "rel.", "unit", "prior"), rows, left=(0, 4)
    )


def correlation_table(est: Estimate) -> str:
    names = est.names
    rows = [(n, *(f"{c:+.3f}" for c in est.correlation[i])) for i, n in enumerate(names)]
    return format_table(("", *names), rows, left=(0,))


def provenance(est: Estimate, data: str, fixed: dict[str, float], extra: dict) -> dict:
    """The [provenance] entries: method, data, estimates, standard errors, correlation, fit.

    Params.to_toml writes each value as JSON, which is valid TOML for numbers, strings, booleans
    and arrays but not for objects, so everything is flat: `estimate_<name>`, `std_error_<name>`,
    `correlation` as rows in the order of `estimated`."""
    names = list(est.names)
    out: dict = {
        "method": "output-error nonlinear least squares (rdip identify, docs/reference/identification.md)",
        "model": est.model,
        "data": data,
        "input": est.input_source,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        **extra,
        "fixed": sorted(fixed),
        "estimated": names,
    }
    for n, v, s in zip(names, est.values, est.std_errors, strict=True):
        out[f"estimate_{n}"] = float(v)
        out[f"std_error_{n}"] = float(s)
    out["correlation"] = [[round(float(c), 6) for c in row] for row in est.correlation]
    for k, (v, s) in est.derived.items():
        out[f"estimate_{k}"] = float(v)
        out[f"std_error_{k}"] = float(s)
    for k, v in est.rms.items():
        out[f"fit_rms_{k}_rad"] = float(v)
    cond = est.condition
    out |= {
        "samples": int(est.t.size),
        "record_s": float(est.t[-1] - est.t[0]),
        "condition_number": float(cond) if np.isfinite(cond) else "inf",
        "identifiable": bool(est.identifiable),
        "statements": list(est.statements),
    }
    return out
