"""TOML text written by hand for the tests (any value, NaN and inf included), so that files
the package's own writer would never produce can be fed to its readers."""

from __future__ import annotations

import json
import math
from typing import Any


def toml_key(k: str) -> str:
    return json.dumps(k)  # a quoted key is valid TOML for any text (or a TOML error: fine too)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)
