"""Design files: every choice the design of a tour makes, in one TOML file (docs/robustness.md).

A `Design` holds the hold and tracking weights, the terminal weight, the estimator's noise
settings, the margins the feedforward keeps inside the catalogue's limits, the controller's
command limit and how a feedforward candidate is chosen. Named designs ship with the package
(`rdip/data/designs/*.toml`): `paper` (the source paper's weights, no margins) and `robust`
(the default, tuned by `rdip tune`). `load_design` reads a name or a file.
"""

from rdip.design.design import (
    DEFAULT_DESIGN,
    Design,
    DesignError,
    EstimatorDesign,
    FeedforwardDesign,
    WeightsDesign,
    design_names,
    load_design,
)

__all__ = [
    "DEFAULT_DESIGN",
    "Design",
    "DesignError",
    "EstimatorDesign",
    "FeedforwardDesign",
    "WeightsDesign",
    "design_names",
    "load_design",
]
