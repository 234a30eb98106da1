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


#: Default of every node's ``max_stamp_lead`` parameter, s: how far ahead of the node's own
#: clock a message's stamp may be (one period of the slowest rate, 1 Hz, fits).
MAX_STAMP_LEAD_S = 1.0
#: Range of ``max_stamp_lead``, s (the same for every node).
MAX_STAMP_LEAD_RANGE = (0.0, 3600.0)


def stamp_lead_error(stamp_ns: int, now_ns: int, max_lead_ns: int, *, topic: str) -> str | None:
    """Why a message stamped ``stamp_ns`` is refused by a node whose clock reads ``now_ns``.

    Runs start at t = 0, so a negative stamp is refused too. A stamp more than
    ``max_lead_ns`` after the node's own clock is forged or from another run (a JointState
    stamped 68 years ahead would otherwise make every later sample look "not after the
    previous one"). All times integer ns.

    Returns:
        None when the stamp is within the window, else the reason (for the log).
    """
    if stamp_ns < 0:
        return (f'{topic} stamped {seconds_from_ns(stamp_ns):.9g} s, before any run starts '
                '(t = 0): refused as forged')
    if stamp_ns - now_ns <= max_lead_ns:
        return None
    return (f'{topic} stamped {seconds_from_ns(stamp_ns):.9g} s is more than max_stamp_lead '
            f'({seconds_from_ns(max_lead_ns):g} s) ahead of this node\'s clock '
            f'({seconds_from_ns(now_ns):.9g} s): refused as forged')
