"""The one JSON-cleaning function of delay_tools (numpy made plain, NaN/inf made ``None``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['finite_or_none', 'jsonable']


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays made plain and NaN/inf replaced by ``None``.

    dict keys become ``str``; tuples and arrays become lists (an (m, n) array a list of m
    lists); bools stay bools, integers ints, floats floats (non-finite ones ``None``).
    Anything else is returned unchanged.
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(float(value)) else None
    return value


def finite_or_none(x: float | None) -> float | None:
    """``float(x)``, or ``None`` for ``None``, NaN and +-inf (a JSON-safe number)."""
    return None if x is None else jsonable(float(x))
