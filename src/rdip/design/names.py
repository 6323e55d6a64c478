"""The named designs shipped with the package (`rdip/data/designs/*.toml`) and the default one.

Light on purpose (the standard library only): the command line lists them in its help.
"""

from __future__ import annotations

from importlib import resources

DEFAULT_DESIGN = "adaptive"


def design_names() -> tuple[str, ...]:
    """The named designs shipped with the package."""
    root = resources.files("rdip") / "data" / "designs"
    return tuple(sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml")))
