"""What every control law shares: the measurement and command records, the law interface, the
tracking error, and the validation of gain vectors.

Sign convention (the only one in this package): the tracking error is

    e = q - q_r   (rad; and e' = qd - qd_r, rad/s),

the measured state minus the reference, as the analysis reports it. A law with positive
"stiffness" gains therefore feeds back ``-k e``; the Gomez laws' paper writes its error the other
way round (q_d - q) and its gains multiply that, which is the same number with both signs flipped.

A law is called once per control tick with the tick time ``now_ns`` and the newest measurement
available to the controller (stamped ``measurement.stamp_ns`` <= ``now_ns``); it returns the effort
to apply from ``now_ns`` on and the reference sample it used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..checks import broadcast_shape, finite_array
from ..errors import LawError
from ..references import ReferenceSample

FloatArray = NDArray[np.float64]
#: A reference trajectory: t (s) -> q_r, qd_r, qdd_r at t.
ReferenceFn = Callable[[float], ReferenceSample]

__all__ = ['Command', 'ControlLaw', 'FloatArray', 'Measurement', 'ReferenceFn', 'gain_vector',
           'tracking_error']


@dataclass(frozen=True)
class Measurement:
    """One joint-state sample: stamp (ns, acquisition time), q (rad) and qd (rad/s), shape (n,)."""

    stamp_ns: int
    position: FloatArray
    velocity: FloatArray


@dataclass(frozen=True)
class Command:
    """What a law returns for one tick: effort (shape (n,)) and the reference it tracked."""

    effort: FloatArray
    reference: ReferenceSample


class ControlLaw(Protocol):
    """The interface the controller node and the offline simulator call."""

    @property
    def name(self) -> str:
        """The law's registry name."""
        ...  # pragma: no cover

    def step(self, now_ns: int, measurement: Measurement) -> Command:
        ...  # pragma: no cover


def tracking_error(q: ArrayLike, q_r: ArrayLike, *, check: bool = True) -> FloatArray:
    """e = q - q_r, the package's one sign convention (module docstring); shapes broadcast.

    Args:
        q: measured positions (rad) or velocities (rad/s), shape (n,) (or anything broadcasting).
        q_r: the reference at the same instant, same unit and shape.
        check: refuse non-finite values and shapes that do not broadcast (default); ``False``
            only subtracts (for laws that let a diverged state produce a non-finite effort).

    Raises:
        LawError: with ``check``, a value is not finite or the shapes do not broadcast.
    """
    if not check:
        return np.asarray(np.asarray(q, dtype=np.float64) - np.asarray(q_r, dtype=np.float64),
                          dtype=np.float64)
    q_arr = finite_array('q', q)
    qr_arr = finite_array('q_r', q_r)
    broadcast_shape(q=q_arr, q_r=qr_arr)
    return np.asarray(q_arr - qr_arr, dtype=np.float64)


def gain_vector(value: ArrayLike, n: int, name: str, *, nonnegative: bool = True) -> FloatArray:
    """A per-joint gain vector of shape (n,) from a scalar (same gain for every joint) or n values.

    Args:
        value: scalar or n numbers (the law's unit, e.g. 1/s^2 or V/rad).
        n: number of joints.
        name: the parameter's name (for the error message).
        nonnegative: also refuse negative gains (the arm laws); ``False`` checks only finiteness
            (the Gomez joint laws).

    Raises:
        LawError: wrong length, non-finite value, or (``nonnegative``) a negative gain.
    """
    if not nonnegative:
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise LawError(f'{name} must be a finite scalar or have {n} entries, got {value!r}')
        return arr
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy() \
        if np.ndim(value) == 0 else np.asarray(value, dtype=np.float64)
    if arr.shape != (n,):
        raise LawError(f'{name} must be a scalar or have {n} entries, got {np.shape(value)}')
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise LawError(f'{name} must be finite and >= 0, got {arr.tolist()}')
    return arr
