"""The one conversion of results into JSON-safe values."""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np


def to_jsonable(x: Any) -> Any:
    """A JSON-safe copy: numpy arrays and scalars to Python, enums to their values, tuples to
    lists, dict keys to strings, non-finite floats to None (JSON has no NaN)."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, enum.Enum):
        return to_jsonable(x.value)
    return x
