"""Designs: every choice the design of a tour makes, in one TOML file (docs/reference/design.md).

A `Design` holds, by section, the hold and tracking weights, the terminal weight, the
estimator's noise settings and adaptive tracking, the margins the feedforward keeps inside the
catalogue's limits and the rule that keeps one of its verified solutions, and the controller's
command and drive limits, lag and latency; its schema (every field's type, unit, range, off
value and meaning) is declared once in `rdip.design.schema`. Named designs ship with the
package (`rdip/data/designs/*.toml`): `paper` (the source paper's), `tube` (the paper's weights,
the feedforward kept by the tube rule) and `adaptive` (the default). `load_design` reads a name
or a file; `with_sets` applies `--set SECTION.KEY=VALUE`.

The names are imported at once (`rdip.design.names`, standard library only); the rest on first
use, so that the command line's help does not load CasADi.
"""

from rdip.design.names import DEFAULT_DESIGN, design_names

_LAZY = ("Design", "DesignError", "design_of_summary", "load_design", "with_sets")

__all__ = ["DEFAULT_DESIGN", "design_names", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        from rdip.design import file

        return getattr(file, name)
    raise AttributeError(f"module 'rdip.design' has no attribute {name!r}")
