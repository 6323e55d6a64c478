"""How a design field is declared, read, checked and written: the machinery behind the design
schema (rdip.design.schema declares the fields with it).

A section of a design file is a frozen dataclass deriving from `Section`; each of its fields is
declared by `spec(default, ...)` with a `Spec`: its kind, unit, meaning, accepted range, off
value and when it is written. `parse_value` reads a field's value from a file (or --set) and
checks it, naming the field; `section_dict` writes a section's canonical form (the file's
content, what the hash is taken of); `parse_section` reads a section's table; `range_text`
says a field's accepted values in words; `fields_table` lists fields as a Markdown table.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from rdip.core.errors import RdipError


class DesignError(RdipError, ValueError):
    """A design file or value is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Spec:
    """What the schema knows of one field. `kind`: number, count, flag, choice, vector (of
    `length` numbers) or margins (the per-transition margins table); [lo, hi] the accepted
    range of a number (of each entry of a vector), `lo_open` excluding lo; `off` the value
    that switches the mechanism off, accepted besides the range; `step` [the field's unit]:
    values must be whole multiples of it; `written`: "always", or "set" (only when not off);
    `requires`: the field of the same section this one means nothing without."""

    kind: str
    unit: str
    meaning: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    off: Any = None
    step: float | None = None
    choices: tuple[str, ...] = ()
    length: int = 0
    written: str = "always"
    requires: str | None = None
    keys: tuple[str, ...] = ()  # margins: the keys of each transition's table


def spec(default, kind: str | None = None, **kw) -> Any:
    """A dataclass field declared with its Spec (`kind` from the default's type if not given)."""
    if kind is None:
        kind = {bool: "flag", int: "count", float: "number", str: "choice", tuple: "vector"}[
            type(default)
        ]
    if kind == "vector":
        kw.setdefault("length", len(default))
    return field(default=default, metadata={"spec": Spec(kind, **kw)})


class Section:
    """A section of the design file (`SECTION`: its name there): valid however it was made
    (every field checked on construction)."""

    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        check_section(self)


@dataclass(frozen=True)
class FieldInfo:
    section: str
    name: str
    default: Any
    spec: Spec

    @property
    def key(self) -> str:
        return f"{self.section}.{self.name}"


def fields_of(cls: type) -> tuple[FieldInfo, ...]:
    """The declared fields of section class `cls`, in file order."""
    return tuple(
        FieldInfo(cls.SECTION, f.name, f.default, f.metadata["spec"])
        for f in dataclasses.fields(cls)
    )


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def range_text(f: FieldInfo) -> str:
    """The accepted values of field `f`, in words (the error messages and the docs' table)."""
    s = f.spec
    if s.kind == "flag":
        return "true or false"
    if s.kind == "choice":
        return " or ".join(f'"{c}"' for c in s.choices)
    lo = "(" if s.lo_open else "["
    rng = f"{lo}{_fmt(s.lo)}, {_fmt(s.hi)}]"
    if s.kind == "count":
        rng = f"{_fmt(s.lo)} .. {_fmt(s.hi)}"
    if s.step is not None:
        rng += f" in whole steps of {_fmt(s.step)}"
    if s.kind == "vector":
        return f"{s.length} numbers, each in {rng}"
    if s.kind == "margins":
        return f"a table of transition numbers >= 1, each a table of {', '.join(s.keys)} in {rng}"
    off = s.off is not None and not (s.lo <= s.off <= s.hi and not (s.lo_open and s.off == s.lo))
    return (
        ("0 (off) or " if off and s.off == 0 else "") + ("" if s.kind == "count" else "in ") + rng
    )


def _in_range(s: Spec, v: float) -> bool:
    if not math.isfinite(v):
        return False
    above = v > s.lo if s.lo_open else v >= s.lo
    if not (above and v <= s.hi):
        return False
    return s.step is None or abs(v / s.step - round(v / s.step)) < 1e-9


def parse_value(f: FieldInfo, v: Any) -> Any:
    """The value of field `f` read from a file (or --set) as the section holds it; DesignError
    naming the field and what it expects."""
    s = f.spec
    where = f"[{f.section}] {f.name}"

    def bad(what: str):
        return DesignError(f"{where} must be {what}, got {v!r}")

    if s.kind == "flag":
        if not isinstance(v, bool):
            raise bad("true or false")
        return v
    if s.kind == "choice":
        if v not in s.choices:
            raise bad(f"one of {', '.join(s.choices)}")
        return v
    if s.kind == "count":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad(f"a whole number, {range_text(f)}")
        if v != s.off and not (s.lo <= v <= s.hi):
            raise bad(range_text(f))
        return v
    if s.kind == "number":
        if not _is_number(v):
            raise bad(f"a number, {range_text(f)}")
        v = float(v)
        if v != s.off and not _in_range(s, v):
            raise DesignError(f"{where} must be {range_text(f)}, got {v:g}")
        return v
    if s.kind == "vector":
        if not isinstance(v, list | tuple) or len(v) != s.length or not all(map(_is_number, v)):
            raise bad(f"a list of {s.length} numbers")
        out = tuple(float(x) for x in v)
        if not all(_in_range(s, x) for x in out):
            raise DesignError(f"{where} must be {range_text(f)}, got {[_fmt(x) for x in out]}")
        return out
    if s.kind == "margins":
        return _parse_margins(f, v)
    raise AssertionError(s.kind)


def _parse_margins(f: FieldInfo, table) -> tuple:
    """{"N": {margin key: value}} as the Feedforward section holds it (sorted by number)."""
    where = f"[{f.section}] {f.name}"
    if isinstance(table, tuple):  # already parsed (a Feedforward built in code)
        table = {str(n): dict(kv) for n, kv in table}
    if not isinstance(table, dict):
        raise DesignError(
            f"{where} must be a table of transition numbers, e.g. "
            f'{{ "12" = {{ theta_margin = 0.2 }} }}, got {table!r}'
        )
    out = {}
    for key, kv in table.items():
        if not str(key).isdigit() or int(key) < 1:
            raise DesignError(f"{where}: {key!r} is not a transition number >= 1")
        if not isinstance(kv, dict) or not kv:
            raise DesignError(f"{where}.{key} must be a table of margins, got {kv!r}")
        unknown = sorted(set(kv) - set(f.spec.keys))
        if unknown:
            raise DesignError(
                f"{where}.{key}: unknown key {unknown[0]!r} (expected one of "
                f"{', '.join(f.spec.keys)})"
            )
        vals = []
        for k in sorted(kv):
            v = kv[k]
            if not (_is_number(v) and _in_range(f.spec, float(v))):
                raise DesignError(
                    f"{where}.{key}.{k} must be {range_text(f).split(' in ')[-1]}, got {v!r}"
                )
            vals.append((k, float(v)))
        if int(key) in out:
            raise DesignError(f"{where}: transition {int(key)} appears twice")
        out[int(key)] = tuple(vals)
    return tuple(sorted(out.items()))


def check_section(obj: Section) -> None:
    """Validate every field of a section object (its __post_init__: ones built in code too)."""
    for f in fields_of(type(obj)):
        v = getattr(obj, f.name)
        parsed = parse_value(f, list(v) if f.spec.kind == "vector" else v)
        if parsed != v and not (f.spec.kind == "number" and parsed == float(v)):
            object.__setattr__(obj, f.name, parsed)


def fields_table(fields: tuple[FieldInfo, ...]) -> str:
    """Every field as a Markdown table: key, default (the paper's), off value, unit, accepted
    values, meaning (`rdip design --fields`; docs/reference/design.md's reference)."""

    def show(v) -> str:
        if v is None:
            return "-"
        if isinstance(v, tuple):
            return "[" + ", ".join(_fmt(x) for x in v) + "]" if v else "{}"
        if isinstance(v, bool):
            return "true" if v else "false"
        return f'"{v}"' if isinstance(v, str) else _fmt(v)

    rows = ["| field | default | off | unit | accepted | meaning |", "|---|---|---|---|---|---|"]
    for f in fields:
        need = f" (with {f.section}.{f.spec.requires} > 0)" if f.spec.requires else ""
        rows.append(
            f"| `{f.key}` | {show(f.default)} | {show(f.spec.off)} | {f.spec.unit} | "
            f"{range_text(f)} | {(f.spec.meaning + need).replace(chr(124), chr(92) + chr(124))} |"
        )
    return "\n".join(rows) + "\n"


def is_off(f: FieldInfo, v: Any) -> bool:
    return f.spec.off is not None and v == f.spec.off


def section_dict(obj: Section) -> dict[str, Any]:
    """The section as the file writes it and the hash takes it: a field `written="set"` only
    when not off, a field that `requires` another only while that one is not off."""
    spec_of = {f.name: f for f in fields_of(type(obj))}
    out = {}
    for f in spec_of.values():
        v = getattr(obj, f.name)
        if f.spec.requires is not None:
            if is_off(spec_of[f.spec.requires], getattr(obj, f.spec.requires)):
                continue
        if f.spec.written == "set" and is_off(f, v):
            continue
        if f.spec.kind == "vector":
            v = list(v)
        elif f.spec.kind == "margins":
            v = {str(n): dict(kv) for n, kv in v}
        out[f.name] = v
    return out


def parse_section(cls: type, table: Any, source: str, retired: dict[str, Any]) -> Section:
    """A section object of class `cls` from its TOML table; unknown keys refused by name,
    `retired` keys ({"section.key": the one value still read}) read and dropped."""
    section = cls.SECTION
    if not isinstance(table, dict):
        raise DesignError(f"{source}: [{section}] must be a table, got {table!r}")
    names = {f.name: f for f in fields_of(cls)}
    kw = {}
    for key, v in table.items():
        old = retired.get(f"{section}.{key}", _NO)
        if old is not _NO:
            if v != old or type(v) is not type(old):
                raise DesignError(
                    f"{source}: [{section}] {key} was retired (only {_toml(old)}, its off "
                    "value, is still read; docs/reference/design.md)"
                )
            continue
        if key not in names:
            raise DesignError(
                f"{source} [{section}]: unknown key {key!r} (expected one of {', '.join(names)})"
            )
        try:
            kw[key] = parse_value(names[key], v)
        except DesignError as e:
            raise DesignError(f"{source}: {e}") from None
    return cls(**kw)


_NO = object()


def _toml(v) -> str:
    return "true" if v is True else "false" if v is False else _fmt(v)
