"""An ablation's folder (`rdip ablation --out`), written and read here: ablation.json (every
figure of the design and of each mechanism switched off, the noise, the verdicts, the
settings) and ablation.md (the table of docs/design.md#ablation)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rdip.core.fileio import atomic_write_text
from rdip.core.outputs import output_folder
from rdip.experiment.records.layout import json_text, read_object

if TYPE_CHECKING:
    from rdip.experiment.studies.ablation import AblationStudy

KIND = "ablation"
ABLATION = "ablation.json"
ABLATION_TABLE = "ablation.md"
FILES = (ABLATION, ABLATION_TABLE)


def write_ablation(out: Path, study: AblationStudy, force: bool = False, cache_dir=None) -> None:
    """The folder, complete or absent."""
    with output_folder(Path(out), KIND, force, cache_dir) as stage:
        atomic_write_text(stage / ABLATION, json_text(study.as_dict()))
        atomic_write_text(stage / ABLATION_TABLE, study.table())


def read_ablation(folder: Path) -> dict:
    """ablation.json of an ablation folder."""
    return read_object(Path(folder) / ABLATION, "missing (is this a folder of `rdip ablation`?)")
