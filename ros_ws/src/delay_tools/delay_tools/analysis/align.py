"""The loop signals of a bag aligned on the ``/joint_states`` ticks, and the tracking error.

The rules (also in every analysis result under ``rules``):

* **Time axis.** ``t`` = ``/joint_states`` header stamp minus the first one, in s of simulated
  time. A window ``START:END`` selects the samples with ``START <= t <= END`` (both ends
  included; either may be left out).
* **Tracking error** ``e = q - q_r`` (rad) at equal stamps of ``/joint_states`` and
  ``/reference`` -- :func:`tracking_error`, the one place this sign convention is written
  (ticks without a reference are left out of the error metrics).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from delay_controller.laws.base import tracking_error as controller_tracking_error
from delay_tools.errors import BagError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from delay_tools.bags.signals import JointStateSeries, RunSignals

__all__ = [
    'COMMAND',
    'DELAYED',
    'ERROR_RULE',
    'NS_PER_S',
    'REFERENCE',
    'STATES',
    'Run',
    'Window',
    'align',
    'match_stamps',
    'parse_window',
    'tracking_error',
    'usable_samples',
]

FloatArray = NDArray[np.float64]
STATES, DELAYED, REFERENCE, COMMAND = ('/joint_states', '/joint_states/delayed', '/reference',
                                       '/joint_command')
#: Nanoseconds per second (stamps and receive times are integer ns).
NS_PER_S = 1_000_000_000
#: The tracking-error rule as stated in every analysis result.
ERROR_RULE = 'e = q - q_r (rad) at equal stamps of /joint_states and /reference'


def tracking_error(position: ArrayLike, reference_position: ArrayLike) -> FloatArray:
    """The tracking error ``e = q - q_r`` (rad): measured minus reference position.

    Args:
        position: ``q``, shape (K, n) (or any shape broadcasting with the reference).
        reference_position: ``q_r`` at the same stamps, same shape.

    Returns:
        ``e``, float64 of the broadcast shape.
    """
    return controller_tracking_error(position, reference_position, check=False)


# ---------------------------------------------------------------------------------- windows


@dataclass(frozen=True)
class Window:
    """A time window in s of ``t`` (see the module rules); ``None`` = open end."""

    start: float | None = None
    end: float | None = None

    @property
    def label(self) -> str:
        """``START:END`` as given (open ends left empty)."""
        a = '' if self.start is None else f'{self.start:g}'
        b = '' if self.end is None else f'{self.end:g}'
        return f'{a}:{b}'


#: Largest window bound, s: about the largest time an int64 of nanoseconds holds.
MAX_WINDOW_S = 9.0e9


def parse_window(text: str) -> Window:
    """Parse ``START:END`` (s; either side may be empty) into a :class:`Window`.

    Raises:
        ValueError: Not of that form, not finite, negative, or END < START.

    """
    if text.count(':') != 1:
        msg = f'window {text!r} is not START:END (seconds, e.g. 2:5, 8: or :1.5)'
        raise ValueError(msg)
    parts: list[float | None] = []
    for part in text.split(':'):
        part = part.strip()
        if not part:
            parts.append(None)
            continue
        try:
            value = float(part)
        except ValueError:
            msg = f'window {text!r}: {part!r} is not a number of seconds'
            raise ValueError(msg) from None
        if not math.isfinite(value) or not 0 <= value <= MAX_WINDOW_S:
            msg = f'window {text!r}: {part!r} must be a finite time in [0, {MAX_WINDOW_S:g}] s'
            raise ValueError(msg)
        parts.append(value)
    start, end = parts
    if start is not None and end is not None and end < start:
        msg = f'window {text!r}: END {end:g} s is before START {start:g} s'
        raise ValueError(msg)
    return Window(start, end)


# ---------------------------------------------------------------------------------- aligned run


@dataclass
class Run:
    """The loop signals aligned on the ``/joint_states`` ticks (K ticks, n joints).

    ``t`` (K,) s from the first stamp; ``position``/``velocity``/``effort`` (K, n) from
    ``/joint_states``; ``reference_*`` and ``error`` (K, n), NaN at ticks without a reference;
    ``has_reference`` (K,) bool; ``command`` (K, n) the ``/joint_command`` effort at equal stamps
    (NaN where none).
    """

    names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray
    reference_position: FloatArray
    reference_velocity: FloatArray
    reference_acceleration: FloatArray
    has_reference: NDArray[np.bool_]
    error: FloatArray
    command: FloatArray
    log_time_ns: NDArray[np.int64]
    duplicate_stamps: int = 0
    #: topic -> reason -> samples left out as malformed (:func:`usable_samples`).
    rejected: dict[str, dict[str, int]] = field(default_factory=dict)
    #: topic -> its joint names, for the loop topics whose names repeat a joint.
    duplicate_names: dict[str, tuple[str, ...]] = field(default_factory=dict)

    @property
    def dt(self) -> float | None:
        """Median sample period (s), ``None`` with fewer than two ticks."""
        if len(self.stamp_ns) < 2:
            return None
        return float(np.median(np.diff(self.stamp_ns))) / NS_PER_S

    def mask(self, window: Window | None) -> NDArray[np.bool_]:
        """Ticks inside ``window`` (every tick for ``None``)."""
        if window is None:
            return np.ones(len(self.t), dtype=bool)
        rel = self.stamp_ns - (self.stamp_ns[0] if len(self.stamp_ns) else 0)
        sel = np.ones(len(rel), dtype=bool)
        if window.start is not None:
            sel &= rel >= round(window.start * NS_PER_S)
        if window.end is not None:
            sel &= rel <= round(window.end * NS_PER_S)
        return sel


def match_stamps(stamps: NDArray[np.int64],
                 other_stamps: NDArray[np.int64]) -> tuple[NDArray[np.intp], NDArray[np.bool_]]:
    """Pair each of ``stamps`` (K,) with a row of ``other_stamps`` (M,) that has the same stamp.

    Returns:
        ``index`` (K,) into ``other_stamps`` (the first such row in file order; meaningless where
        there is none) and ``hit`` (K,) bool, true where there is one.
    """
    if len(other_stamps) == 0:
        return np.zeros(len(stamps), dtype=np.intp), np.zeros(len(stamps), dtype=bool)
    order = np.argsort(other_stamps, kind='stable')
    sorted_stamps = other_stamps[order]
    pos = np.minimum(np.searchsorted(sorted_stamps, stamps), len(sorted_stamps) - 1)
    return order[pos], sorted_stamps[pos] == stamps


def _on_stamps(stamps: NDArray[np.int64], other_stamps: NDArray[np.int64],
               values: FloatArray, n: int) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``values`` (M, n) of the rows whose stamp equals each of ``stamps`` (NaN where none)."""
    out = np.full((len(stamps), n), np.nan)
    index, hit = match_stamps(stamps, other_stamps)
    out[hit] = values[index[hit]]
    return out, hit


#: Reasons a sample is left out (the keys of ``Run.rejected``).
WRONG_LENGTH = 'wrong-length arrays'
OUTSIDE_RUN = 'stamps outside the run'


def usable_samples(series: JointStateSeries) -> tuple[NDArray[np.bool_], dict[str, int]]:
    """Which messages of a JointState topic are data: not malformed, not stamped outside the run.

    A message is malformed when an array has neither n entries nor none
    (``series.wrong_length``); a stamp is outside the run when it lies farther than the run's
    length (message count x median stamp step) from the topic's median stamp -- a forged or
    corrupt stamp such as 2**31 s in a run of seconds.

    Returns:
        ``keep`` (N,) bool and the count left out per reason.
    """
    stamps = series.stamp_ns
    n = len(stamps)
    wrong = series.wrong_length if len(series.wrong_length) == n else np.zeros(n, dtype=bool)
    keep = ~wrong
    outside = np.zeros(n, dtype=bool)
    good = stamps[keep]
    steps = np.diff(np.unique(good))
    if len(steps) > 1 and (step := float(np.median(steps))) > 0:
        centre = float(np.median(good))
        outside = keep & (np.abs(stamps.astype(np.float64) - centre) > len(good) * step)
        keep &= ~outside
    return keep, {WRONG_LENGTH: int(wrong.sum()), OUTSIDE_RUN: int(outside.sum())}


def _only_usable(series: JointStateSeries | None, topic: str,
                 rejected: dict[str, dict[str, int]],
                 duplicate_names: dict[str, tuple[str, ...]]) -> JointStateSeries | None:
    """``series`` without its malformed samples (counted into ``rejected``); ``None`` for a
    reference or command topic whose joint names repeat (recorded in ``duplicate_names``)."""
    if series is None:
        return None
    if series.duplicate_names:  # which value is whose? not read at all (flagged instead)
        duplicate_names[topic] = series.names
        if topic != STATES:
            return None
    keep, counts = usable_samples(series)
    if any(counts.values()):
        rejected[topic] = {k: v for k, v in counts.items() if v}
    if keep.all():
        return series
    return replace(series, stamp_ns=series.stamp_ns[keep], log_time_ns=series.log_time_ns[keep],
                   publish_time_ns=series.publish_time_ns[keep],
                   position=series.position[keep], velocity=series.velocity[keep],
                   effort=series.effort[keep], wrong_length=series.wrong_length[keep])


def align(signals: RunSignals) -> Run:
    """Align ``/reference`` and ``/joint_command`` on the ``/joint_states`` ticks.

    Raises:
        BagError: The bag has no ``/joint_states`` topic, or ``/reference`` lacks a joint.

    """
    rejected: dict[str, dict[str, int]] = {}
    duplicate_names: dict[str, tuple[str, ...]] = {}
    states = _only_usable(signals.series.get(STATES), STATES, rejected, duplicate_names)
    if states is None:
        msg = f'{signals.path}: bag has no {STATES} (sensor_msgs/JointState) topic'
        raise BagError(msg)
    names = states.names
    n = len(names)
    stamps = states.stamp_ns
    keep = np.arange(len(stamps))
    duplicates = 0
    if len(stamps) > 1 and not (np.diff(stamps) > 0).all():
        order = np.argsort(stamps, kind='stable')
        uniq = np.concatenate(([True], np.diff(stamps[order]) > 0))
        duplicates = int((~uniq).sum())
        keep = order[uniq]
        stamps = stamps[keep]
    position = states.position[keep]
    reference = _only_usable(signals.series.get(REFERENCE), REFERENCE, rejected,
                             duplicate_names)
    ref = {key: np.full((len(stamps), n), np.nan) for key in ('position', 'velocity', 'effort')}
    has_ref = np.zeros(len(stamps), dtype=bool)
    if reference is not None:
        try:
            cols = [reference.names.index(j) for j in names]
        except ValueError:
            msg = (f'{signals.path}: {REFERENCE} names {reference.names} do not cover the joints '
                   f'{names} of {STATES}')
            raise BagError(msg) from None
        for key in ref:
            ref[key], has_ref = _on_stamps(stamps, reference.stamp_ns,
                                           getattr(reference, key)[:, cols], n)
    command_series = _only_usable(signals.series.get(COMMAND), COMMAND, rejected,
                                  duplicate_names)
    command = np.full((len(stamps), n), np.nan)
    if command_series is not None and set(names) <= set(command_series.names):
        cols = [command_series.names.index(j) for j in names]
        command, _ = _on_stamps(stamps, command_series.stamp_ns, command_series.effort[:, cols],
                                n)
    t = (stamps - stamps[0]) / NS_PER_S if len(stamps) else np.zeros(0)
    return Run(names=names, stamp_ns=stamps, t=t, position=position,
               velocity=states.velocity[keep], effort=states.effort[keep],
               reference_position=ref['position'], reference_velocity=ref['velocity'],
               reference_acceleration=ref['effort'], has_reference=has_ref,
               error=tracking_error(position, ref['position']), command=command,
               log_time_ns=states.log_time_ns[keep], duplicate_stamps=duplicates,
               rejected=rejected, duplicate_names=duplicate_names)
