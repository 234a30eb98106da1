"""Array checks shared by the laws, the references and the sample history (ROS-free)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import LawError

FloatArray = NDArray[np.float64]


def finite_array(name: str, value: ArrayLike) -> FloatArray:
    """``value`` as a float64 array (any shape).

    Raises:
        LawError: a value is not finite (the message names ``name``).
    """
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise LawError(f'{name} must be finite, got {value!r}')
    return arr


def broadcast_shape(**arrays: FloatArray) -> tuple[int, ...]:
    """The common broadcast shape of the named arrays.

    Raises:
        LawError: the shapes do not broadcast (the message lists every named shape).
    """
    try:
        return np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError:
        shapes = {k: a.shape for k, a in arrays.items()}
        raise LawError(f'shapes do not broadcast: {shapes}') from None
