"""The `Design` of a tour and its TOML file (the one owner of the design-file format).

A design holds every choice the design of a tour makes, in the sections its schema declares
(rdip.design.schema: the fields, their types, units, ranges and meanings):

    format = "rdip-design"      # required
    version = 1                 # required
    name = "adaptive"
    description = "..."
    [hold] ...  [tracking] ...  [estimator] ...  [feedforward] ...  [controller] ...

Every section and key may be left out (its default, the paper's choice, applies) but `format`
and `version`; unknown keys are refused by name. `--set SECTION.KEY=VALUE` changes one field on
the command line (`with_sets`), validated as the file is, and recorded in the design the run
writes.
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from rdip.core.fileio import atomic_write_text
from rdip.core.model import STATE_NAMES
from rdip.design.fields import (
    DesignError,
    fields_of,
    parse_section,
    parse_value,
    range_text,
    section_dict,
)
from rdip.design.names import DEFAULT_DESIGN, design_names
from rdip.design.schema import (
    FIELD,
    FIELDS,
    RETIRED,
    SECTIONS,
    Controller,
    Estimator,
    Feedforward,
    Hold,
    Tracking,
)

FORMAT = "rdip-design"
VERSION = 1
TOP_KEYS = ("format", "version", "name", "description", *SECTIONS)


@dataclass(frozen=True)
class Design:
    """Every choice of a tour's design, by section (rdip.design.schema); `Design()` is the
    paper's design. `design.controller.latency_max`, `design.get("controller.latency_max")`."""

    name: str = "paper"
    description: str = ""
    hold: Hold = field(default_factory=Hold)
    tracking: Tracking = field(default_factory=Tracking)
    estimator: Estimator = field(default_factory=Estimator)
    feedforward: Feedforward = field(default_factory=Feedforward)
    controller: Controller = field(default_factory=Controller)

    def get(self, key: str) -> Any:
        """The value of field `key` ("section.name")."""
        section, name = _split(key)
        return getattr(getattr(self, section), name)

    def with_values(self, values: dict[str, Any]) -> Design:
        """This design with the fields `values` ({"section.name": value}) changed, each
        validated as a file's value is (DesignError naming the field)."""
        sections = {s: {} for s in SECTIONS}
        for key, v in values.items():
            section, name = _split(key)
            sections[section][name] = parse_value(FIELD[key], v)
        return replace(
            self,
            **{s: replace(getattr(self, s), **kv) for s, kv in sections.items() if kv},
        )

    def as_dict(self) -> dict[str, Any]:
        """The file's content as plain data: the canonical form (rdip.design.schema's rules)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "description": self.description,
            **{s: section_dict(getattr(self, s)) for s in SECTIONS},
        }

    def content_hash(self) -> str:
        """16 hex digits of SHA-256 over every choice (not the name or description)."""
        d = self.as_dict()
        d.pop("name"), d.pop("description")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def renamed(self, name: str, description: str = "") -> Design:
        return replace(self, name=name, description=description)

    def to_toml_text(self, provenance: dict[str, Any] | None = None) -> str:
        """The design file: every field of the schema with its meaning, unit and range as a
        comment (a field that does not count, `requires` off, is written as it is)."""
        lines = [
            "# rdip design file: every choice the design of a tour makes (docs/reference/design.md).",
            f"# State order of q: {', '.join(STATE_NAMES)}.",
            f"# content hash of these choices: {self.content_hash()}",
            f'format = "{FORMAT}"',
            f"version = {VERSION}",
            f"name = {json.dumps(self.name)}",
            f"description = {json.dumps(self.description)}",
        ]
        for section, cls in SECTIONS.items():
            title = " ".join(cls.__doc__.split()).split(": ", 1)[1].split(". ")[0].rstrip(".")
            lines += ["", f"[{section}]  # {title}"]
            obj = getattr(self, section)
            for f in fields_of(cls):
                s = f.spec
                lines.append(f"# {s.meaning} [{s.unit}; {range_text(f)}]")
                v = getattr(obj, f.name)
                if s.kind == "margins":
                    v = {str(n): dict(kv) for n, kv in v}
                lines.append(f"{f.name} = {toml_value(v)}")
        if provenance:
            lines += ["", "[provenance]"]
            lines += [f"{k} = {toml_value(v)}" for k, v in provenance.items()]
        return "\n".join(lines) + "\n"

    def to_toml(self, path: str | Path, provenance: dict[str, Any] | None = None) -> None:
        atomic_write_text(Path(path), self.to_toml_text(provenance))

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str) -> Design:
        if not isinstance(data, dict):
            raise DesignError(f"{source}: a design is a table, got {data!r}")
        data = dict(data)
        data.pop("provenance", None)
        unknown = sorted(set(data) - set(TOP_KEYS))
        if unknown:
            raise DesignError(
                f"{source}: unknown key {unknown[0]!r} (expected one of {', '.join(TOP_KEYS)})"
            )
        if data.get("format") != FORMAT:
            raise DesignError(
                f"{source}: 'format' must be \"{FORMAT}\", got {data.get('format')!r}"
            )
        if data.get("version") != VERSION:
            raise DesignError(f"{source}: 'version' must be {VERSION}, got {data.get('version')!r}")
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], str):
                raise DesignError(f"{source}: '{key}' must be a string, got {data[key]!r}")
        return cls(
            name=data.get("name", Path(source).stem),
            description=data.get("description", ""),
            **{s: parse_section(c, data.get(s, {}), source, RETIRED) for s, c in SECTIONS.items()},
        )

    @classmethod
    def from_toml(cls, path: str | Path) -> Design:
        from rdip.core.fileio import read_toml

        path = Path(path)
        if not path.exists() and not path.is_symlink():
            raise DesignError(
                f"{path}: no such design file (or a design name: {', '.join(design_names())})"
            )
        return cls.from_mapping(read_toml(path, DesignError, "design file"), str(path))


def _split(key: str) -> tuple[str, str]:
    if key not in FIELD:
        raise DesignError(
            f"unknown design field {key!r} (expected SECTION.KEY, one of "
            f"{', '.join(f.key for f in FIELDS)})"
        )
    section, _, name = key.partition(".")
    return section, name


def parse_set(text: str) -> tuple[str, Any]:
    """`SECTION.KEY=VALUE` (--set) -> (key, value): VALUE in TOML syntax (a bare word is a
    string: candidate=tube); the value's checks are the file's (`Design.with_values`)."""
    key, eq, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or not raw:
        raise DesignError(
            f"--set {text!r}: expected SECTION.KEY=VALUE, e.g. controller.latency_max=0"
        )
    _split(key)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if not raw.replace("_", "").replace("-", "").isalnum():
            raise DesignError(f"--set {key}: {raw!r} is no TOML value") from None
        value = raw
    return key, value


def with_sets(design: Design, sets: list[str]) -> Design:
    """`design` with every --set SECTION.KEY=VALUE applied in order; the description says what
    the command line changed (the values and the content hash record it)."""
    if not sets:
        return design
    values = dict(parse_set(s) for s in sets)
    try:
        changed = design.with_values(values)
    except DesignError as e:
        raise DesignError(f"--set: {e}") from None
    said = ", ".join(f"{k} = {toml_value(changed.get(k))}" for k in values)
    note = f"Changed on the command line (--set): {said}."
    return replace(changed, description=f"{design.description} {note}".strip())


def toml_value(v) -> str:
    """v as a TOML value: booleans, strings, numbers, lists and (inline) tables of them."""
    if isinstance(v, dict):
        return (
            "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
        )
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def design_of_summary(summary: dict, source: str) -> Design:
    """The design a run folder's summary.json records; folders written before design files
    existed flew the paper's design."""
    if "design" not in summary:
        return load_design("paper")
    if not isinstance(summary["design"], dict):
        raise DesignError(f"{source}: field 'design' must be a table")
    return Design.from_mapping(summary["design"], f"{source} field 'design'")


def load_design(spec: str | Path | None = None) -> Design:
    """A named design ('paper', 'tube', 'adaptive') or a design file; None: the default design."""
    spec = DEFAULT_DESIGN if spec is None else spec
    if isinstance(spec, str) and spec in design_names():
        text = (resources.files("rdip") / "data" / "designs" / f"{spec}.toml").read_text("utf-8")
        return Design.from_mapping(tomllib.loads(text), f"design '{spec}'")
    path = Path(spec)
    if not path.suffix and not path.exists():
        raise DesignError(
            f"unknown design {str(spec)!r} (expected a design file or one of "
            f"{', '.join(design_names())})"
        )
    return Design.from_toml(path)
