"""rdip: transition control of a rotary double inverted pendulum."""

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

__version__ = "0.1.0"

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
]
