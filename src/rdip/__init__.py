"""rdip: transition control of a rotary double inverted pendulum."""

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
