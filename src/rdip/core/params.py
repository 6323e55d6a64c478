"""Physical parameters of the rig (docs/reference/model.md#parameters), their validation, TOML files and content hash.

The default `Params()` is the paper's rig. Every field is in SI units; `Params.fields()` lists the
unit and meaning of each, `Params.ranges()` the range it is accepted in. Conventions
(docs/reference/model.md#axes-and-inertia): arm frame x radial along the arm, z up; each pendulum's body
frame has x parallel to the arm and z from its pivot through its centre of mass.

Validation (every `Params`, however made): every field finite and within the plausible range of
its kind for a tabletop-to-lab-scale rig (`RANGES`), each inertia tensor one a rigid body can
have, each pendulum's radius of gyration sqrt(I/M) within [GYRATION_MIN, GYRATION_MAX], its
viscous friction at most DAMPING_RATIO_MAX times critical and its Coulomb friction at most
COULOMB_RATIO_MAX (a tenth) of the gravity torque of the pendulum held horizontal. A value
outside is a one-line ParamsError naming the field, the value and the accepted range with
units. The ranges and these checks live in rdip.core.param_ranges.

Coulomb friction (`fc1`, `fc2`) came after the paper's 19 fields: they are OPTIONAL_FIELDS, 0 when
a file does not give them, and left out of the content hash while they are 0, so every parameter
set of before keeps its hash (caches and run folders key on it).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdip.core.errors import ParamsError
from rdip.core.fileio import atomic_write_text

# RANGES, FieldRange and critical_damping live in rdip.core.param_ranges now (still importable here).
from rdip.core.param_ranges import (
    COULOMB_RATIO_MAX,
    DAMPING_RATIO_MAX,
    GYRATION_MAX,
    GYRATION_MIN,
    RANGES,
    FieldRange,
    _check_coulomb,
    _check_damping,
    _check_gyration_of_fields,
    _check_inertia_tensor,
    _check_value,
    _show,
    critical_damping,
    gravity_torque,
)


def _p(default: float, unit: str, doc: str, kind: str) -> Any:
    return field(
        default=default, metadata={"unit": unit, "doc": doc, "kind": kind, "range": RANGES[kind]}
    )


@dataclass(frozen=True)
class Params:
    """Rig parameters, SI units. Frozen: derive variants with `replace(**changes)`.

    `kind` in each field's metadata drives validation: its `range` (a FieldRange, from RANGES)
    is where the field is accepted, `range.rule` what ties it to other fields (module docstring).
    """

    M1: float = _p(0.187, "kg", "mass of pendulum 1", "mass")
    M2: float = _p(0.132, "kg", "mass of pendulum 2", "mass")
    Ixx1: float = _p(
        1.0415e-3, "kg m^2", "pendulum 1 inertia about its CoM, body x (arm axis)", "inertia"
    )
    Iyy1: float = _p(4.3569e-3, "kg m^2", "pendulum 1 inertia about its CoM, body y", "inertia")
    Izz1: float = _p(
        3.3179e-3, "kg m^2", "pendulum 1 inertia about its CoM, body z (along link)", "inertia"
    )
    Ixz1: float = _p(
        3.7770e-4, "kg m^2", "pendulum 1 product of inertia xz about its CoM", "product"
    )
    Ixx2: float = _p(
        8.8210e-4, "kg m^2", "pendulum 2 inertia about its CoM, body x (arm axis)", "inertia"
    )
    Iyy2: float = _p(4.9793e-3, "kg m^2", "pendulum 2 inertia about its CoM, body y", "inertia")
    Izz2: float = _p(
        4.8178e-3, "kg m^2", "pendulum 2 inertia about its CoM, body z (along link)", "inertia"
    )
    Ixz2: float = _p(
        1.9823e-4, "kg m^2", "pendulum 2 product of inertia xz about its CoM", "product"
    )
    l1: float = _p(0.072, "m", "pendulum 1 pivot to its CoM", "length")
    l2: float = _p(0.133, "m", "pendulum 2 pivot to its CoM", "length")
    L1: float = _p(0.1645, "m", "pendulum 1 pivot to pendulum 2 pivot", "length")
    R1: float = _p(0.1625, "m", "arm axis to pendulum 1 pivot plane, radial", "length")
    r1: float = _p(0.1597, "m", "arm axis to pendulum 1 CoM, radial", "length")
    r2: float = _p(0.0209, "m", "radial offset of pendulum 2 CoM beyond R1 (may be <= 0)", "offset")
    c1: float = _p(2.41e-6, "N m s/rad", "viscous friction of joint 1 (alpha)", "damping")
    c2: float = _p(1.09e-6, "N m s/rad", "viscous friction of joint 2 (beta, relative)", "damping")
    fc1: float = _p(0.0, "N m", "Coulomb friction torque of joint 1 (alpha)", "coulomb")
    fc2: float = _p(0.0, "N m", "Coulomb friction torque of joint 2 (beta, relative)", "coulomb")
    g: float = _p(9.81, "m/s^2", "gravitational acceleration", "gravity")

    def __post_init__(self) -> None:
        self._validate(ranges=True)

    def _validate(self, ranges: bool) -> None:
        for f in dataclasses.fields(self):
            _check_value(f.name, getattr(self, f.name), f.metadata, ranges)
        for k in ("1", "2"):
            if ranges:
                _check_gyration_of_fields(self, k)
            _check_inertia_tensor(
                k,
                getattr(self, "Ixx" + k),
                getattr(self, "Iyy" + k),
                getattr(self, "Izz" + k),
                getattr(self, "Ixz" + k),
                getattr(self, "M" + k) if ranges else None,
            )
            if ranges:
                _check_damping(self, k)
                _check_coulomb(self, k)

    @classmethod
    def without_ranges(cls, **values: float) -> Params:
        """A parameter set that is a model but no rig (e.g. pendulum 2 scaled to nothing for a
        single-pendulum recording, rdip.identify.synthetic): every rigid-body check, but not the
        plausible ranges. `replace` on it validates the ranges again."""
        names = cls.names()
        values = {n: 0.0 for n in OPTIONAL_FIELDS} | values
        if set(values) != set(names):
            raise ParamsError(f"without_ranges: expected the fields {', '.join(names)}")
        obj = cls.__new__(cls)
        for n in names:
            object.__setattr__(obj, n, values[n])
        obj._validate(ranges=False)
        for n in names:
            object.__setattr__(obj, n, float(values[n]))
        return obj

    @staticmethod
    def fields() -> tuple[tuple[str, str, str], ...]:
        """(name, unit, description) of every field, in the canonical order."""
        return tuple(
            (f.name, f.metadata["unit"], f.metadata["doc"]) for f in dataclasses.fields(Params)
        )

    @staticmethod
    def ranges() -> dict[str, FieldRange]:
        """{field name: the range it is accepted in (in its unit)}, in the canonical order."""
        return {f.name: f.metadata["range"] for f in dataclasses.fields(Params)}

    def accepted(self, name: str) -> tuple[float, float]:
        """The interval field `name` is accepted in given the other fields of `self` (the
        static range narrowed by the radius-of-gyration, damping and positive-definiteness
        rules; open for a product of inertia, and the triangle inequality still applies)."""
        r = self.ranges()[name]
        kind = _KINDS[name]
        k = name[-1]
        if kind == "inertia":
            m = getattr(self, "M" + k)
            return max(r.lo, m * GYRATION_MIN**2), min(r.hi, m * GYRATION_MAX**2)
        if kind == "damping":
            return r.lo, DAMPING_RATIO_MAX * critical_damping(self, k)
        if kind == "coulomb":
            return r.lo, COULOMB_RATIO_MAX * gravity_torque(self, k)
        if kind == "product":  # positive definite only if |Ixz| < sqrt(Ixx Izz)
            bound = math.sqrt(getattr(self, "Ixx" + k) * getattr(self, "Izz" + k))
            return -bound, bound
        return r.lo, r.hi

    def accepted_text(self, name: str) -> str:
        """`accepted(name)` for people: '[0.001, 50]', '(-0.00186, 0.00186)' (open ends)."""
        lo, hi = self.accepted(name)
        opened = _KINDS[name] == "product"
        return f"{'(' if opened else '['}{lo:.3g}, {hi:.3g}{')' if opened else ']'}"

    @staticmethod
    def names() -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(Params))

    @staticmethod
    def index() -> dict[str, int]:
        """{field name: its position in `vector()`}: the one parameter index map."""
        return dict(_INDEX)

    def replace(self, **changes: float) -> Params:
        """A copy with some fields changed (validated like any new instance)."""
        unknown = set(changes) - set(self.names())
        if unknown:
            raise ParamsError(f"unknown parameter field(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in self.names()}

    def vector(self) -> np.ndarray:
        """All fields as a float array of shape (21,) (NP), in `names()` order (the model's `p`)."""
        return np.array([getattr(self, n) for n in self.names()], dtype=float)

    @classmethod
    def from_vector(cls, p: np.ndarray) -> Params:
        p = np.asarray(p, dtype=float).reshape(-1)
        if p.size != len(cls.names()):
            raise ParamsError(f"parameter vector: expected {len(cls.names())} values, got {p.size}")
        return cls(**dict(zip(cls.names(), map(float, p), strict=True)))

    def content_hash(self) -> str:
        """Stable 16-hex-digit SHA-256 of the values (shortest round-trip repr), order-fixed;
        an optional field enters only when it is not 0 (module docstring)."""
        # + 0.0 maps -0.0 to 0.0, so equal objects hash equal.
        payload = json.dumps(
            {
                n: repr(float(v) + 0.0)
                for n, v in self.as_dict().items()
                if not (n in OPTIONAL_FIELDS and v == 0.0)
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    # ---- files -------------------------------------------------------------------------------

    @classmethod
    def from_toml(cls, path: str | Path) -> Params:
        """Read a parameter file. Every field must be given but the OPTIONAL_FIELDS (0 if
        absent); an optional `[provenance]` table is ignored here (it records how the values
        were obtained). Errors name the file and field."""
        from rdip.core.fileio import read_toml

        data = read_toml(path, ParamsError, "parameter file")
        return cls.from_mapping(data, source=str(path))

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "parameters") -> Params:
        names = cls.names()
        data = {k: v for k, v in data.items() if k != "provenance"}
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ParamsError(
                f"{source}: unknown key {_show(unknown[0])} (expected the fields "
                f"{', '.join(names)})"
            )
        data = {n: 0.0 for n in OPTIONAL_FIELDS} | data
        missing = [n for n in names if n not in data]
        if missing:
            raise ParamsError(f"{source}: missing key '{missing[0]}' ({_describe(missing[0])})")
        values = {}
        for n in names:
            v = data[n]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ParamsError(
                    f"{source}: field '{n}' must be a number in {_unit(n)}, got {_show(v)}"
                )
            try:
                values[n] = float(v)
            except OverflowError:  # a TOML integer beyond the float range
                raise ParamsError(
                    f"{source}: field '{n}' = {_show(v)} is outside the accepted range "
                    f"{range_text(n)} ({_describe(n)})"
                ) from None
        try:
            return cls(**values)
        except ParamsError as e:
            raise ParamsError(f"{source}: {e}") from None

    def to_toml(self, path: str | Path, provenance: dict[str, Any] | None = None) -> None:
        """Write the parameters as an annotated TOML file (atomically)."""
        atomic_write_text(Path(path), self.to_toml_text(provenance))

    def to_toml_text(self, provenance: dict[str, Any] | None = None) -> str:
        lines = [
            "# rdip rig parameters, SI units. Edit the values for your own rig;",
            f"# every key is required but {', '.join(OPTIONAL_FIELDS)} (0 if absent).",
            "# Conventions: docs/reference/model.md in the rdip repository.",
            f"# content hash of these values: {self.content_hash()}",
            "",
        ]
        for name, unit, doc in self.fields():
            value = repr(float(getattr(self, name)))
            lines.append(f"{name:<5} = {value:<22} # [{unit}] {doc}; accepted {range_text(name)}")
        if provenance:
            lines += ["", "[provenance]"]
            for k, v in provenance.items():
                lines.append(f"{k} = {json.dumps(v)}")
        return "\n".join(lines) + "\n"


# Fields added after the paper's 19: 0 when a file leaves them out, hashed only when not 0.
OPTIONAL_FIELDS = ("fc1", "fc2")
_INDEX = {name: i for i, name in enumerate(Params.names())}
_KINDS = {f.name: f.metadata["kind"] for f in dataclasses.fields(Params)}


def range_text(name: str) -> str:
    """Where field `name` is accepted, for people: '[0.001, 50] kg', '[M (0.1 mm)^2, M (5 m)^2]
    kg m^2'... (the rule, for a field tied to others; `Params.accepted` gives the numbers)."""
    r = Params.ranges()[name]
    return r.rule or r.text(_unit(name))


def _unit(name: str) -> str:
    return {n: u for n, u, _ in Params.fields()}[name]


def _describe(name: str) -> str:
    return {n: f"{d}, in {u}" for n, u, d in Params.fields()}[name]
