"""Channel delay statistics: every release on ``/joint_states/delayed`` measured.

* **Delays** on ``/joint_states/delayed``: in lockstep the relay releases exactly one message per
  tick, so the n-th delayed message was released at the tick of the n-th ``/joint_states``
  message; its delay is that tick minus its header stamp (simulated time). Without that pairing
  (realtime runs, unequal counts) the release time is the last ``/clock`` value received before
  the delayed message (approximate). **Initial history**: before any sample is due the relay
  repeats the first sample; of the leading run of releases of the first sample, all but the last
  are *history releases* (excluded from the statistics, counted in ``history_releases``); the last
  one is that sample's own release (delay ``d``) unless the run lasts to the end of the bag.
  Every other sample's delay is taken at its first release; later releases of the same sample are
  ``repeats``. ``dropped`` = input samples never released although due before the last release
  (``stamp + expected delay <= last release tick``); the rest are ``in_flight``. A release whose
  stamp is older than one released before it is a ``reordering``. ``p50``/``p95`` use numpy's
  linear interpolation. Wall-clock figures (recorder receive times) are reported apart under
  ``delay.wall``: ``receipt`` = receipt of the delayed copy minus receipt of the original
  measurement, ``hop`` = receipt of the delayed message minus receipt of the tick's
  ``/joint_states`` (the relay hop plus recorder jitter).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from delay_tools.analysis.align import DELAYED, NS_PER_S, STATES, match_stamps

if TYPE_CHECKING:
    from delay_tools.analysis.align import Run
    from delay_tools.bags.signals import RunSignals

__all__ = ['Channel', 'channel_delays', 'delay_stats']


@dataclass
class Channel:
    """Per release on the delayed topic (N releases, in receipt order).

    ``stamp_ns`` header stamps, ``release_ns`` release ticks (sim time), ``delay_ns``,
    ``history`` / ``repeat`` / ``counted`` masks (``counted``: the releases in the statistics),
    ``receipt_wall_ns`` / ``hop_wall_ns`` wall-clock latencies (``-1`` where undefined).
    """

    stamp_ns: NDArray[np.int64]
    release_ns: NDArray[np.int64]
    delay_ns: NDArray[np.int64]
    history: NDArray[np.bool_]
    repeat: NDArray[np.bool_]
    counted: NDArray[np.bool_]
    receipt_wall_ns: NDArray[np.int64]
    hop_wall_ns: NDArray[np.int64]
    method: str
    stats: dict[str, Any] = field(default_factory=dict)


def delay_stats(values: NDArray[np.int64]) -> dict[str, float | None]:
    """``mean``, ``p50``, ``p95``, ``max``, ``min``, ``std`` (s) of ns values (N,), exact for
    equal values; every entry ``None`` when empty."""
    if len(values) == 0:
        return {'mean': None, 'p50': None, 'p95': None, 'max': None, 'min': None, 'std': None}
    mean_ns = int(values.sum()) / len(values)
    return {
        'mean': mean_ns / NS_PER_S,
        'p50': float(np.percentile(values, 50)) / NS_PER_S,
        'p95': float(np.percentile(values, 95)) / NS_PER_S,
        'max': int(values.max()) / NS_PER_S,
        'min': int(values.min()) / NS_PER_S,
        'std': float(np.std(values.astype(np.float64))) / NS_PER_S,
    }


def _histogram(delays: NDArray[np.int64], dt_ns: int | None) -> dict[str, list[float] | list[int]]:
    if len(delays) == 0:
        return {'edges': [], 'counts': []}
    lo, hi = int(delays.min()), int(delays.max())
    if dt_ns and dt_ns > 0 and (delays % dt_ns == 0).all() and (hi - lo) // dt_ns < 200:
        k = np.arange(lo // dt_ns, hi // dt_ns + 2)
        edges = (k - 0.5) * dt_ns
    else:
        edges = np.linspace(lo, hi if hi > lo else lo + 1, 51)
    counts, edges = np.histogram(delays, bins=edges)
    return {'edges': (edges / NS_PER_S).tolist(), 'counts': counts.tolist()}


def _expected_delay_ns(manifest: dict[str, Any], dt_ns: int | None) -> tuple[Any, int | None]:
    """The manifest's delay model and the release delay it implies on the tick grid."""
    model = manifest.get('delay_model')
    if model is None and isinstance(manifest.get('scenario'), dict) and \
            'delay' in manifest['scenario']:
        model = {'kind': 'constant', 'delay': manifest['scenario']['delay'],
                 'source': 'scenario.delay'}
    if not isinstance(model, dict) or model.get('kind') != 'constant':
        return model, None
    try:
        d_ns = round(float(model['delay']) * NS_PER_S)
    except (KeyError, TypeError, ValueError):
        return model, None
    if dt_ns and dt_ns > 0:
        d_ns = -(-d_ns // dt_ns) * dt_ns  # the first tick t >= stamp + d
    return model, d_ns


def channel_delays(signals: RunSignals, run: Run) -> Channel | None:
    """Measure the delay of every release on ``/joint_states/delayed`` (module rules).

    Returns:
        The per-release arrays with ``stats`` (the JSON ``delay`` object), or ``None`` if the bag
        has no delayed topic.

    """
    delayed = signals.series.get(DELAYED)
    states = signals.series.get(STATES)
    if delayed is None or states is None:
        return None
    manifest = signals.manifest()
    stamp = delayed.stamp_ns
    n = len(stamp)
    mode = manifest.get('mode', 'lockstep')
    if mode == 'lockstep' and n == len(states.stamp_ns):
        release = states.stamp_ns.copy()
        method = 'lockstep: n-th delayed message released at the tick of the n-th /joint_states'
    else:
        clock = signals.clock
        src_log, src_stamp = (clock.log_time_ns, clock.stamp_ns) if clock is not None and \
            len(clock.stamp_ns) else (states.log_time_ns, states.stamp_ns)
        at = np.searchsorted(src_log, delayed.log_time_ns, side='right') - 1
        release = np.where(at >= 0, src_stamp[np.maximum(at, 0)], stamp)
        method = 'approximate: the last /clock value received before the delayed message'
    delay = release - stamp
    # Initial history: the leading run of releases of the first sample, all but its last.
    history = np.zeros(n, dtype=bool)
    if n:
        run_len = int(np.argmax(stamp != stamp[0])) if (stamp != stamp[0]).any() else n
        history[:run_len - 1] = True
        if run_len == n:
            history[:] = True
    # Each remaining sample at its first release; later ones are repeats.
    rest = np.flatnonzero(~history)
    repeat = np.zeros(n, dtype=bool)
    if len(rest):
        _, first = np.unique(stamp[rest], return_index=True)
        first_mask = np.zeros(len(rest), dtype=bool)
        first_mask[first] = True
        repeat[rest[~first_mask]] = True
    counted = ~history & ~repeat
    counted_idx = np.flatnonzero(counted)
    released_stamps = stamp[counted_idx]
    reorderings = 0
    if len(released_stamps) > 1:
        running_max = np.maximum.accumulate(released_stamps)
        reorderings = int(np.count_nonzero(released_stamps[1:] < running_max[:-1]))
    # Wall clock: receipt of the delayed copy minus receipt of the original measurement.
    original, matched = match_stamps(stamp, states.stamp_ns)
    receipt = np.where(matched, delayed.log_time_ns - states.log_time_ns[original], -1)
    hop = delayed.log_time_ns - states.log_time_ns if n == len(states.stamp_ns) \
        else np.full(n, -1, dtype=np.int64)
    dt_ns = round(run.dt * NS_PER_S) if run.dt else None
    model, expected = _expected_delay_ns(manifest, dt_ns)
    delays = delay[counted_idx]
    # Dropped: input samples never released, although due before the last release.
    released_set = np.unique(stamp)
    never = ~np.isin(states.stamp_ns, released_set)
    horizon = int(release.max()) if n else 0
    due_delay = expected if expected is not None else (int(delays.max()) if len(delays) else 0)
    due = states.stamp_ns + due_delay <= horizon
    stats: dict[str, Any] = delay_stats(delays)
    stats.update({
        'dropped': int(np.count_nonzero(never & due)),
        'in_flight': int(np.count_nonzero(never & ~due)),
        'count': len(delays),
        'releases': n,
        'history_releases': int(history.sum()),
        'repeats': int(repeat.sum()),
        'reorderings': reorderings,
        'unmatched': int(np.count_nonzero(~matched)),
        'histogram': _histogram(delays, dt_ns),
        'method': method,
        'clock': 'simulated time (header stamps and release ticks)',
        'model': model,
        'expected': expected / NS_PER_S if expected is not None else None,
    })
    if expected is not None and len(delays):
        deviation = int(np.max(np.abs(delays - expected)))
        stats.update(max_deviation=deviation / NS_PER_S, matches_model=deviation == 0)
    else:
        stats.update(max_deviation=None, matches_model=None)
    wall_sel = counted & (receipt >= 0)
    stats['wall'] = {
        'clock': 'wall (recorder receive times), not simulated time',
        'receipt': delay_stats(receipt[wall_sel]),
        'hop': delay_stats(hop[counted & (hop >= 0)]) if n == len(states.stamp_ns)
        else delay_stats(np.zeros(0, dtype=np.int64)),
    }
    return Channel(stamp, release, delay, history, repeat, counted, receipt, hop, method, stats)
