"""Physical parameters of the rig (docs/model.md#parameters), their validation, TOML files and content hash.

The default `Params()` is the paper's rig. Every field is in SI units; `Params.fields()` lists the
unit and meaning of each. Conventions (docs/model.md#axes-and-inertia): arm frame x radial along the arm, z up;
each pendulum's body frame has x parallel to the arm and z from its pivot through its centre of mass.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rdip.core.errors import ParamsError
from rdip.core.fileio import atomic_write_text

# Relative slack on the triangle inequality of principal moments: Table 1's pendulum 1 satisfies it
# with a margin of only 6e-4 relative, so only rounding-level violations may pass.
_TRIANGLE_SLACK = 1e-9


def _p(default: float, unit: str, doc: str, kind: str) -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc, "kind": kind})


@dataclass(frozen=True)
class Params:
    """Rig parameters, SI units. Frozen: derive variants with `replace(**changes)`.

    `kind` in each field's metadata drives validation: 'mass', 'length', 'inertia' and 'gravity'
    must be > 0, 'product' (products of inertia) and 'offset' any finite value, 'damping' >= 0.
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
    g: float = _p(9.81, "m/s^2", "gravitational acceleration", "gravity")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _check_value(f.name, getattr(self, f.name), f.metadata["kind"], f.metadata["unit"])
        for k in ("1", "2"):
            _check_inertia_tensor(
                k,
                getattr(self, "Ixx" + k),
                getattr(self, "Iyy" + k),
                getattr(self, "Izz" + k),
                getattr(self, "Ixz" + k),
            )

    @staticmethod
    def fields() -> tuple[tuple[str, str, str], ...]:
        """(name, unit, description) of every field, in the canonical order."""
        return tuple(
            (f.name, f.metadata["unit"], f.metadata["doc"]) for f in dataclasses.fields(Params)
        )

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
        """All fields as a float array of shape (19,), in `names()` order (the model's `p`)."""
        return np.array([getattr(self, n) for n in self.names()], dtype=float)

    @classmethod
    def from_vector(cls, p: np.ndarray) -> Params:
        p = np.asarray(p, dtype=float).reshape(-1)
        if p.size != len(cls.names()):
            raise ParamsError(f"parameter vector: expected {len(cls.names())} values, got {p.size}")
        return cls(**dict(zip(cls.names(), map(float, p), strict=True)))

    def content_hash(self) -> str:
        """Stable 16-hex-digit SHA-256 of the values (shortest round-trip repr), order-fixed."""
        # + 0.0 maps -0.0 to 0.0, so equal objects hash equal.
        payload = json.dumps(
            {n: repr(float(v) + 0.0) for n, v in self.as_dict().items()}, sort_keys=True
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:16]

    # ---- files -------------------------------------------------------------------------------

    @classmethod
    def from_toml(cls, path: str | Path) -> Params:
        """Read a parameter file. Every field must be given; an optional `[provenance]` table is
        ignored here (it records how the values were obtained). Errors name the file and field."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_bytes().decode("utf-8"))
        except FileNotFoundError:
            raise ParamsError(f"{path}: no such parameter file") from None
        except OSError as e:
            raise ParamsError(f"{path}: cannot read the parameter file ({e.strerror})") from None
        except UnicodeDecodeError as e:
            raise ParamsError(f"{path}: not valid UTF-8 ({e})") from None
        except tomllib.TOMLDecodeError as e:
            raise ParamsError(f"{path}: not valid TOML ({e})") from None
        return cls.from_mapping(data, source=str(path))

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "parameters") -> Params:
        names = cls.names()
        data = {k: v for k, v in data.items() if k != "provenance"}
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ParamsError(
                f"{source}: unknown key '{unknown[0]}' (expected the fields {', '.join(names)})"
            )
        missing = [n for n in names if n not in data]
        if missing:
            raise ParamsError(f"{source}: missing key '{missing[0]}' ({_describe(missing[0])})")
        values = {}
        for n in names:
            v = data[n]
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ParamsError(
                    f"{source}: field '{n}' must be a number in {_unit(n)}, got {v!r}"
                )
            values[n] = float(v)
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
            "# every key is required. Conventions: docs/model.md in the rdip repository.",
            f"# content hash of these values: {self.content_hash()}",
            "",
        ]
        for name, unit, doc in self.fields():
            value = repr(float(getattr(self, name)))
            lines.append(f"{name:<5} = {value:<22} # [{unit}] {doc}")
        if provenance:
            lines += ["", "[provenance]"]
            for k, v in provenance.items():
                lines.append(f"{k} = {json.dumps(v)}")
        return "\n".join(lines) + "\n"


_INDEX = {name: i for i, name in enumerate(Params.names())}


def _unit(name: str) -> str:
    return {n: u for n, u, _ in Params.fields()}[name]


def _describe(name: str) -> str:
    return {n: f"{d}, in {u}" for n, u, d in Params.fields()}[name]


def _check_value(name: str, value: Any, kind: str, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParamsError(f"field '{name}' must be a number in {unit}, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParamsError(f"field '{name}' must be finite, got {v}")
    if kind in ("mass", "length", "inertia", "gravity") and v <= 0:
        what = {
            "mass": "mass",
            "length": "length",
            "inertia": "principal inertia",
            "gravity": "gravitational acceleration",
        }[kind]
        raise ParamsError(f"field '{name}' is a {what} and must be > 0 {unit}, got {v}")
    if kind == "damping" and v < 0:
        raise ParamsError(
            f"field '{name}' is a friction coefficient and must be >= 0 {unit}, got {v}"
        )


def _check_inertia_tensor(k: str, ixx: float, iyy: float, izz: float, ixz: float) -> None:
    """The tensor [[Ixx,0,Ixz],[0,Iyy,0],[Ixz,0,Izz]] must be one a rigid body can have."""
    tensor = np.array([[ixx, 0.0, ixz], [0.0, iyy, 0.0], [ixz, 0.0, izz]])
    principal = np.linalg.eigvalsh(tensor)
    if principal[0] <= 0:
        raise ParamsError(
            f"pendulum {k}: inertia tensor (Ixx{k}, Iyy{k}, Izz{k}, Ixz{k}) is not positive definite "
            f"(smallest principal moment {principal[0]:.4g} kg m^2); |Ixz{k}| is too large"
        )
    a, b, c = principal
    if a + b < c * (1 - _TRIANGLE_SLACK):
        raise ParamsError(
            f"pendulum {k}: inertia tensor (Ixx{k}, Iyy{k}, Izz{k}, Ixz{k}) violates the triangle "
            f"inequality of principal moments ({a:.5g} + {b:.5g} < {c:.5g} kg m^2): no rigid body has it"
        )
