"""Past samples keyed by stamps, read back a fixed delay later (the delay-based law's e(t - h)).

The delay must be a whole number of sample periods (Gomez, Sec. 4: the advice for a digital
implementation); :func:`delay_steps` converts and checks it in seconds, :class:`StampedHistory`
stores and reads samples in integer nanoseconds.
"""

from __future__ import annotations

import bisect

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .checks import finite_array
from .errors import LawError

FloatArray = NDArray[np.float64]

__all__ = ['NS_PER_S', 'StampedHistory', 'delay_steps']

NS_PER_S = 1_000_000_000


def delay_steps(h: float, dt: float, *, rtol: float = 1e-9) -> int:
    """h / dt as an integer, for a delay h (s) that must be a multiple of the period dt (s).

    Raises:
        LawError: dt <= 0, h < 0, or h not an integer multiple of dt (within rtol of dt).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise LawError(f'sample period dt must be > 0, got {dt!r}')
    if not (np.isfinite(h) and h >= 0):
        raise LawError(f'delay h must be >= 0, got {h!r}')
    steps = round(h / dt)
    if abs(h - steps * dt) > rtol * dt:
        raise LawError(f'delay h = {h!r} s is not an integer multiple of the sample period '
                       f'dt = {dt!r} s (h/dt = {h / dt!r})')
    return int(steps)


class StampedHistory:
    """Past samples keyed by integer nanosecond stamps, read back at stamp - h.

    Samples are pushed with strictly increasing stamps, nominally every ``period_ns``. A read at
    ``stamp_ns - delay_ns`` returns the newest sample whose stamp is <= that target plus
    ``tolerance_ns`` (default half a period, which absorbs stamp jitter and picks the sample on
    the grid point exactly when stamps lie on a grid); when no such sample exists yet (the
    history is shorter than the delay) it returns ``initial``. The delay must be an integer
    multiple of the period (the paper's Sec. 4 advice for a digital implementation).

    Args:
        period_ns: sample period, ns (> 0).
        initial: value returned before enough history exists (e.g. e(theta) = phi(theta) = 0),
            any shape; pushed values must have the same shape.
        max_delay_ns: the longest delay that will be read, ns (>= 0); older samples are dropped.
        tolerance_ns: see above; 0 <= tolerance_ns < period_ns.

    Raises:
        LawError: bad period, delay, tolerance or initial value.
    """

    def __init__(self, period_ns: int, initial: ArrayLike, *, max_delay_ns: int,
                 tolerance_ns: int | None = None) -> None:
        if not isinstance(period_ns, (int, np.integer)) or period_ns <= 0:
            raise LawError(f'period_ns must be an integer > 0, got {period_ns!r}')
        self._period = int(period_ns)
        self._check_delay('max_delay_ns', max_delay_ns)
        self._max_delay = int(max_delay_ns)
        tol = self._period // 2 if tolerance_ns is None else tolerance_ns
        if not isinstance(tol, (int, np.integer)) or not 0 <= tol < self._period:
            raise LawError(f'tolerance_ns must be an integer in [0, period_ns), '
                           f'got {tolerance_ns!r}')
        self._tol = int(tol)
        self._initial = finite_array('initial', initial).copy()
        self._stamps: list[int] = []
        self._values: list[FloatArray] = []
        self._trimmed = False

    @property
    def period_ns(self) -> int:
        """Sample period, ns."""
        return self._period

    @property
    def max_delay_ns(self) -> int:
        """Longest delay that can be read, ns."""
        return self._max_delay

    def __len__(self) -> int:
        return len(self._stamps)

    def _check_delay(self, name: str, delay_ns: int) -> int:
        if not isinstance(delay_ns, (int, np.integer)) or delay_ns < 0:
            raise LawError(f'{name} must be an integer >= 0 (ns), got {delay_ns!r}')
        if delay_ns % self._period:
            raise LawError(f'{name} = {delay_ns} ns is not an integer multiple of the sample '
                           f'period '
                           f'{self._period} ns ({delay_ns / self._period:.6g} periods)')
        return int(delay_ns) // self._period

    def reset(self) -> None:
        """Forget every sample (e.g. after the clock jumps back)."""
        self._stamps.clear()
        self._values.clear()
        self._trimmed = False

    def push(self, stamp_ns: int, value: ArrayLike) -> None:
        """Store ``value`` at ``stamp_ns``.

        Raises:
            LawError: stamp not an integer, not newer than the last one, or value of the wrong
                shape or not finite.
        """
        if not isinstance(stamp_ns, (int, np.integer)):
            raise LawError(f'stamp_ns must be an integer (ns), got {stamp_ns!r}')
        if self._stamps and stamp_ns <= self._stamps[-1]:
            raise LawError(f'stamp_ns must increase: {stamp_ns} after {self._stamps[-1]} '
                           '(call reset() after a clock jump)')
        arr = finite_array('value', value)
        if arr.shape != self._initial.shape:
            raise LawError(f'value must have shape {self._initial.shape}, got {arr.shape}')
        self._stamps.append(int(stamp_ns))
        self._values.append(arr.copy())
        # Keep the newest sample at or before (newest - max_delay); drop anything older.
        horizon = int(stamp_ns) - self._max_delay - self._period
        drop = bisect.bisect_right(self._stamps, horizon) - 1
        if drop > 0:
            del self._stamps[:drop]
            del self._values[:drop]
            self._trimmed = True

    def delayed(self, stamp_ns: int, delay_ns: int) -> FloatArray:
        """The sample at ``stamp_ns - delay_ns`` (or ``initial`` before the history starts).

        Raises:
            LawError: delay not a multiple of the period, negative, longer than max_delay_ns,
                or a target newer than the newest sample or older than the kept history.
        """
        self._check_delay('delay_ns', delay_ns)
        if delay_ns > self._max_delay:
            raise LawError(f'delay_ns = {delay_ns} exceeds max_delay_ns = {self._max_delay}')
        if not isinstance(stamp_ns, (int, np.integer)):
            raise LawError(f'stamp_ns must be an integer (ns), got {stamp_ns!r}')
        target = int(stamp_ns) - int(delay_ns)
        if self._stamps and target - self._tol > self._stamps[-1]:
            raise LawError(f'no sample yet at stamp {target} ns (newest is {self._stamps[-1]} ns)')
        idx = bisect.bisect_right(self._stamps, target + self._tol) - 1
        if idx < 0:
            if self._trimmed:
                raise LawError(f'stamp {target} ns is older than the kept history (from '
                               f'{self._stamps[0]} ns; max_delay_ns = {self._max_delay})')
            return self._initial.copy()
        return self._values[idx].copy()
