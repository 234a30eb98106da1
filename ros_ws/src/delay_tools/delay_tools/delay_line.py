"""The relay's core: a constant delay applied to stamped samples, sample-exact.

A sample stamped ``s`` becomes due at the first tick ``t`` with ``t >= s + d``. At every tick the
line releases exactly one sample: the newest one that is due, or - before any sample is old enough -
the very first sample received (the delay-differential equation's initial history: the state is
taken to have been constant at its first value for all t < t0).
"""

from __future__ import annotations

from collections import deque
from typing import Deque, Generic, TypeVar

from .errors import RelayError

T = TypeVar('T')


class DelayLine(Generic[T]):
    """Constant-delay line over integer-nanosecond stamps.

    Args:
        delay_ns: the delay d in ns (>= 0).
    """

    def __init__(self, delay_ns: int) -> None:
        if not isinstance(delay_ns, int) or delay_ns < 0:
            raise RelayError(f'delay must be >= 0 ns, got {delay_ns!r}')
        self.delay_ns = delay_ns
        self._pending: Deque[tuple[int, T]] = deque()
        self._current: tuple[int, T] | None = None
        self._last_stamp: int | None = None

    def push(self, stamp_ns: int, item: T) -> None:
        """Accept a sample; stamps must increase strictly (lockstep: one per tick)."""
        if self._last_stamp is not None and stamp_ns <= self._last_stamp:
            raise RelayError(
                f'sample stamp {stamp_ns} ns is not after the previous one ({self._last_stamp} ns)')
        self._last_stamp = stamp_ns
        self._pending.append((stamp_ns, item))
        if self._current is None:
            self._current = (stamp_ns, item)  # initial history until something is due

    def release(self, now_ns: int) -> tuple[int, T]:
        """The (stamp, item) to emit at tick ``now_ns``: newest due sample, else initial history.

        Raises:
            RelayError: if no sample was ever pushed.
        """
        while self._pending and self._pending[0][0] + self.delay_ns <= now_ns:
            self._current = self._pending.popleft()
        if self._current is None:
            raise RelayError('no sample received yet: nothing to release')
        return self._current

    def pop_due(self, now_ns: int) -> list[tuple[int, T]]:
        """Realtime form: every sample due at ``now_ns``, oldest first, each returned once."""
        due: list[tuple[int, T]] = []
        while self._pending and self._pending[0][0] + self.delay_ns <= now_ns:
            self._current = self._pending.popleft()
            due.append(self._current)
        return due

    def push_and_release(self, stamp_ns: int, item: T) -> tuple[int, T]:
        """Lockstep form: the incoming sample's stamp is the current tick."""
        self.push(stamp_ns, item)
        return self.release(stamp_ns)

    @property
    def pending(self) -> int:
        """Samples held and not yet due."""
        return len(self._pending)
