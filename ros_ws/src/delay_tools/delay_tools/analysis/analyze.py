"""Offline analysis of a recorded run: tracking metrics, loop facts, the channel as it really was.

Everything is computed from the bag alone (:func:`delay_tools.bags.signals.load_signals`),
vectorised over ticks, by modules with one job each:

* :mod:`~delay_tools.analysis.align`: time axis, windows, the tracking error ``e = q - q_r``;
* :mod:`~delay_tools.analysis.metrics`: joint metrics, final window, stability verdict;
* :mod:`~delay_tools.analysis.delays`: channel delay statistics;
* :mod:`~delay_tools.analysis.loop_facts`: ticks, real-time factor, stalls;
* :mod:`~delay_tools.analysis.report`: ``report.md`` and the CSV tables.

Each states its rules in its docstring; :data:`RULES` repeats them, one line each, in every
result (``summary['rules']``).

This module is the entry: :func:`analyze` and :func:`analyze_bag` put the pieces together into an
:class:`Analysis`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from delay_tools.analysis.align import ERROR_RULE, Run, Window, align, parse_window
from delay_tools.analysis.delays import Channel, channel_delays, delay_stats
from delay_tools.analysis.loop_facts import loop_facts
from delay_tools.analysis.metrics import (
    DEFAULT_ERROR_LIMIT,
    DEFAULT_FINAL_FRACTION,
    DEFAULT_GROWTH_FACTOR,
    DEFAULT_GROWTH_FLOOR,
    effort_limits,
    joint_metrics,
    stability_verdict,
)
from delay_tools.analysis.validity import VALIDITY_RULE, run_validity
from delay_tools.bags.signals import RunSignals, load_signals
from delay_tools.jsonable import jsonable

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

__all__ = [
    'DEFAULT_ERROR_LIMIT',
    'DEFAULT_FINAL_FRACTION',
    'DEFAULT_GROWTH_FACTOR',
    'RULES',
    'Analysis',
    'Window',
    'analyze',
    'analyze_bag',
    'judged',
    'json_ready',
    'parse_window',
]

RULES = {
    'time': 't = /joint_states stamp minus the first one (s, simulated time); windows '
            'START:END include both ends',
    'error': ERROR_RULE,
    'final_window': 'the last final_fraction (default 20 %) of the window duration: '
                    't >= t_end - final_fraction * (t_end - t_start)',
    'effort': 'applied effort from /joint_states (N m); saturation_time = ticks with '
              '|effort| >= the manifest effort_limit, times dt',
    'verdict': 'unstable if any value is NaN/inf, or a joint |e| in the final window exceeds '
               'error_limit (default 1 rad), or a joint error envelope (max |e|) in the final '
               'window exceeds growth_factor (default 1.5) x its envelope before it and 1e-3 '
               'rad; else stable',
    'delay': 'sim time from header stamp to the release tick on /joint_states/delayed (lockstep: '
             'the tick of the n-th /joint_states message); initial-history releases (the leading '
             'repeats of the first sample before it is due) excluded; each other sample at its '
             'first release; dropped = due but never released; p50/p95 numpy linear',
    'delay_wall': 'wall clock (recorder receive times): receipt = delayed copy minus original, '
                  'hop = delayed message minus the same tick\'s /joint_states',
    'validity': VALIDITY_RULE,
    'stall': 'a tick whose /joint_states arrived > max(10 x median gap, 5 ms) wall time after '
             'the previous one',
}


# ---------------------------------------------------------------------------------- analysis


@dataclass
class Analysis:
    """One analysed bag: the signals, the aligned run, the channel and the JSON-ready summary."""

    signals: RunSignals
    run: Run
    channel: Channel | None
    summary: dict[str, Any]

    @property
    def name(self) -> str:
        """The bag's name (directory or file stem)."""
        path = self.signals.path
        return path.stem if path.is_file() else path.name


def analyze(signals: RunSignals, *, windows: Sequence[Window] = (),
            final_fraction: float = DEFAULT_FINAL_FRACTION,
            error_limit: float = DEFAULT_ERROR_LIMIT,
            growth_factor: float = DEFAULT_GROWTH_FACTOR) -> Analysis:
    """Analyse decoded signals: metrics, verdict, loop facts, channel (module rules).

    Args:
        signals: From :func:`delay_tools.bags.signals.load_signals`.
        windows: Extra time windows to report metrics and a verdict for.
        final_fraction: Share of a window's duration that is its final window, in (0, 1].
        error_limit: Final-window |e| above which the run is unstable (rad).
        growth_factor: Final/earlier envelope ratio above which the run is unstable.

    Returns:
        The :class:`Analysis`; ``summary`` holds the JSON contract keys ``joints``, ``delay``,
        ``loop``, ``verdict`` and more.

    Raises:
        BagError: The bag lacks ``/joint_states``.
        ValueError: A bad option value.

    """
    if not 0 < final_fraction <= 1:
        msg = f'final_fraction must be in (0, 1], got {final_fraction!r}'
        raise ValueError(msg)
    if not error_limit > 0 or not growth_factor >= 1:
        msg = f'error_limit must be > 0 and growth_factor >= 1, got {error_limit!r}, ' \
              f'{growth_factor!r}'
        raise ValueError(msg)
    run = align(signals)
    manifest = signals.manifest()
    limits = effort_limits(manifest, len(run.names))
    options = {'final_fraction': final_fraction}
    verdict_options = {**options, 'error_limit': error_limit, 'growth_factor': growth_factor}
    channel = channel_delays(signals, run)
    empty_delay = {**delay_stats(np.zeros(0, dtype=np.int64)), 'dropped': None}
    summary: dict[str, Any] = {
        'bag': str(signals.path),
        'name': signals.path.stem if signals.path.is_file() else signals.path.name,
        'storage': signals.storage,
        'messages': signals.message_count,
        'counts': dict(signals.counts),
        'types': dict(signals.types),
        'joints': joint_metrics(run, None, effort_limit=limits, **options),
        'delay': channel.stats if channel is not None else empty_delay,
        'loop': loop_facts(signals, run),
        'verdict': judged(stability_verdict(run, None, **verdict_options),
                          run_validity(signals, run)),
        'windows': [],
        'manifest': manifest,
        'options': {**verdict_options, 'growth_floor': DEFAULT_GROWTH_FLOOR},
        'rules': RULES,
    }
    for window in windows:
        sel = run.mask(window)
        span = run.t[sel]
        summary['windows'].append({
            'window': window.label,
            'start': float(span[0]) if len(span) else None,
            'end': float(span[-1]) if len(span) else None,
            'samples': int(sel.sum()),
            'joints': joint_metrics(run, window, effort_limit=limits, **options),
            'verdict': stability_verdict(run, window, **verdict_options),
        })
    return Analysis(signals, run, channel, summary)


def judged(stability: dict[str, Any], validity: dict[str, Any]) -> dict[str, Any]:
    """The run's verdict: the stability verdict, unless the run cannot be judged.

    Args:
        stability: From :func:`~delay_tools.analysis.metrics.stability_verdict`.
        validity: From :func:`~delay_tools.analysis.validity.run_validity`.

    Returns:
        ``stability`` itself (plus ``validity``) when ``validity`` has no verdict; else a copy
        whose ``verdict`` is ``invalid``/``incomplete`` and whose ``reason`` is why, with the
        stability verdict kept under ``stability_verdict`` (and its reason under
        ``stability_reason``) for reference.
    """
    out = {**stability, 'validity': validity}
    if validity['verdict'] is None:
        return out
    out.update(verdict=validity['verdict'], reason=validity['reason'],
               stability_verdict=stability['verdict'], stability_reason=stability['reason'])
    return out


def analyze_bag(path: str | Path, *, windows: Sequence[Window] = (),
                progress: Callable[[int, int], None] | None = None,
                **options: float) -> Analysis:
    """Read a bag and analyse it; ``summary['timing']`` holds read and analysis seconds.

    Raises:
        BagError: Missing, truncated or corrupt bag, or no ``/joint_states``.

    """
    started = time.perf_counter()
    signals = load_signals(path, progress=progress)
    read = time.perf_counter() - started
    result = analyze(signals, windows=windows, **options)
    total = time.perf_counter() - started
    result.summary['timing'] = {'read_seconds': read, 'analysis_seconds': total - read,
                                'messages_per_second': signals.message_count / total
                                if total > 0 else None}
    return result


def json_ready(value: Any) -> Any:
    """``value`` with numpy scalars/arrays made plain and NaN/inf replaced by ``None``.

    The package's one JSON-cleaning function is :func:`delay_tools.jsonable.jsonable`.
    """
    return jsonable(value)
