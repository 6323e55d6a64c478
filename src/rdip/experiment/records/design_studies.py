"""The folders of the studies of designs that end in one table, written and read here: an
ablation (`rdip ablation --out`: ablation.json, ablation.md) and a comparison of designs
(`rdip compare --out`: compare.json, compare.md). The JSON holds every figure, the settings
and (ablation) the noise and the verdicts; the Markdown is the table the command prints."""

from __future__ import annotations

from pathlib import Path

from rdip.core.fileio import atomic_write_text
from rdip.core.outputs import output_folder
from rdip.experiment.records.layout import json_text, read_object

ABLATION = "ablation"  # the folder kind, and its files' stem
COMPARE = "compare"
KINDS = (ABLATION, COMPARE)


def files(kind: str) -> tuple[str, str]:
    """(the JSON's name, the table's name) of a folder of `kind`."""
    return f"{kind}.json", f"{kind}.md"


def write_design_study(out: Path, kind: str, study, force: bool = False, cache_dir=None) -> None:
    """`study` (with `as_dict()` and `table()`) as a folder of `kind`, complete or absent."""
    doc, table = files(kind)
    with output_folder(Path(out), kind, force, cache_dir) as stage:
        atomic_write_text(stage / doc, json_text(study.as_dict()))
        atomic_write_text(stage / table, study.table())


def read_design_study(folder: Path, kind: str) -> dict:
    """The JSON of a folder of `kind`."""
    return read_object(
        Path(folder) / files(kind)[0], f"missing (is this a folder of `rdip {kind}`?)"
    )
