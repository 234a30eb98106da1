"""Seconds <-> integer nanoseconds, written once for every package of the project.

Times on the loop are integer nanoseconds (stamps, ticks, delays); the models and laws take float
seconds. ``seconds_from_ns`` is the one ns -> s conversion (``t_ns * 1e-9``, the exact float
expression every lockstep run has always used, so runs stay bit-identical); ``ns_from_seconds``
rounds to the nearest nanosecond.
"""

from __future__ import annotations

import math

from .errors import ModelError

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000


def seconds_from_ns(t_ns: int) -> float:
    """Integer nanoseconds ``t_ns`` (ns) to float seconds (s)."""
    return t_ns * 1e-9


def ns_from_seconds(seconds: float) -> int:
    """Float ``seconds`` (s) to integer nanoseconds (ns), rounded to the nearest nanosecond."""
    return int(round(seconds * 1e9))


def period_ns_from_rate(rate_hz: float) -> int:
    """Control period in integer nanoseconds (ns) for ``rate_hz`` (Hz).

    Raises:
        ModelError: if the rate is not positive or 1e9 / rate_hz is not an integer number of ns.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ModelError(f'rate_hz must be a finite number > 0, got {rate_hz!r}')
    period = 1e9 / rate_hz
    period_ns = int(round(period))
    if period_ns <= 0 or abs(period - period_ns) > 1e-6:
        raise ModelError(f'rate_hz={rate_hz!r} gives a period of {period!r} ns, not a whole number')
    return period_ns


def rate_from_period_ns(period_ns: int) -> float:
    """Rate (Hz) of a period of ``period_ns`` integer nanoseconds."""
    return 1e9 / period_ns
