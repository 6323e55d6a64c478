"""rdip: transition control of a rotary double inverted pendulum.

The model (`dynamics`, `linearize`, `energy`, `Params`) is imported at once; the pipeline's
calls (`solve`, `plan`, `fly`, `montecarlo`, `robustness`, `hold`; rdip.api) and `load_design`,
`load_catalogue` on first use.
"""

from rdip._version import __version__
from rdip.core.errors import CatalogueError, ParamsError, RdipError
from rdip.core.model import (
    STATE_NAMES,
    STATE_UNITS,
    dynamics,
    energy,
    jacobi_integral,
    linearize,
    mass_matrix_form,
)
from rdip.core.params import Params

_API = ("solve", "plan", "fly", "montecarlo", "robustness", "hold", "Solutions", "HoldFlight")
_LAZY = {
    **dict.fromkeys(_API, "rdip.api"),
    "load_design": "rdip.design.file",
    "Design": "rdip.design.file",
    "load_catalogue": "rdip.feedforward.catalogue",
}

__all__ = [
    "STATE_NAMES",
    "STATE_UNITS",
    "CatalogueError",
    "Params",
    "ParamsError",
    "RdipError",
    "__version__",
    "dynamics",
    "energy",
    "jacobi_integral",
    "linearize",
    "mass_matrix_form",
    *_LAZY,
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rdip' has no attribute {name!r}")
