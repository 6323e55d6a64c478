"""Design files: every choice the design of a tour makes, in one TOML file (docs/design.md).

A `Design` holds the hold and tracking weights, the terminal weight, the estimator's noise
settings, the margins the feedforward keeps inside the catalogue's limits, the controller's
command limit and how a feedforward candidate is chosen. Named designs ship with the package
(`rdip/data/designs/*.toml`): `paper` (the source paper's weights, no margins), `robust` (tuned
by `rdip tune`) and `adaptive` (the default: `robust` with adaptive tracking). `load_design`
reads a name or a file.

The names are imported at once (`rdip.design.names`, standard library only); the rest on first
use, so that the command line's help does not load CasADi.
"""

from rdip.design.names import DEFAULT_DESIGN, design_names

_LAZY = (
    "Design",
    "DesignError",
    "EstimatorDesign",
    "FeedforwardDesign",
    "WeightsDesign",
    "load_design",
)

__all__ = ["DEFAULT_DESIGN", "design_names", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        from rdip.design import design

        return getattr(design, name)
    raise AttributeError(f"module 'rdip.design' has no attribute {name!r}")
