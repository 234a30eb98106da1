"""The run summary printed by the launcher: tracking error, torque, speed, from the bag alone."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from delay_tools.analysis.align import REFERENCE, STATES, align
from delay_tools.analysis.metrics import max_abs, rms
from delay_tools.bags.signals import RunSignals, load_signals
from delay_tools.errors import BagError

__all__ = ['REALTIME_KEYS', 'SCHEDULING_KEYS', 'format_summary', 'summarize', 'tracking_error']

#: The plant's realtime period statistics (its final /diagnostics) the summary carries.
REALTIME_KEYS = ('deadline_misses', 'periods_on_time', 'achieved_rate_hz', 'period_p50_us',
                 'period_p99_us', 'period_max_us')
#: The plant's realtime scheduling outcomes (text: what was granted, or why not).
SCHEDULING_KEYS = ('realtime_priority', 'cpu_dma_latency')


def tracking_error(signals: RunSignals) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """The tracking error at the ticks that have a reference (:func:`.align.align`).

    Returns:
        ``stamps_ns`` (K,), ``error`` (K, n) rad (``e = q - q_r``), the joint names.

    Raises:
        BagError: The bag has no ``/joint_states`` or no ``/reference`` topic.
    """
    for topic in (STATES, REFERENCE):
        if topic not in signals.series:
            raise BagError(f'{signals.path}: bag has no {topic} topic')
    run = align(signals)
    hit = run.has_reference
    return run.stamp_ns[hit], run.error[hit], run.names


def summarize(path: str | Path) -> dict[str, Any]:
    """Per-joint RMS/max tracking error (rad), peak applied effort, loop speed of one bag."""
    signals = load_signals(path)
    stamps, error, names = tracking_error(signals)
    states = signals.series['/joint_states']
    applied = states.effort
    joints = {}
    for j, name in enumerate(names):
        joints[name] = {
            'rms_error': rms(error[:, j]),
            'max_error': max_abs(error[:, j]),
            'effort_peak': max_abs(applied[~np.isnan(applied[:, j]), j]),
        }
    diag = signals.plant_diagnostics
    wall = float(diag.get('wall_seconds', 'nan'))
    sim = float(diag.get('sim_seconds', 'nan'))
    ticks = int(diag.get('ticks_published', len(states.stamp_ns)))
    realtime: dict[str, Any] = {key: float(diag[key]) for key in REALTIME_KEYS if key in diag}
    if realtime:  # what the operating system granted the plant (delay_plant.scheduling)
        realtime.update({key: diag[key] for key in SCHEDULING_KEYS if key in diag})
    return {
        'bag': str(Path(path)),
        'joints': joints,
        'loop': {
            'ticks': ticks,
            'dt': float(np.median(np.diff(states.stamp_ns)) * 1e-9) if len(states.stamp_ns) > 1
            else None,
            'steps_per_second': ticks / wall if wall > 0 else None,
            'realtime_factor': sim / wall if wall > 0 else None,
            'wall_seconds': wall,
            **({'realtime': realtime} if realtime else {}),
        },
        'counts': signals.counts,
    }


def _cell(value: Any, fmt: str) -> str:
    """``value`` formatted, or ``-`` when it is missing (``None``)."""
    return '-' if value is None else format(value, fmt)


def format_summary(summary: dict[str, Any]) -> str:
    """A short table for the terminal (``-`` for a value the bag cannot give)."""
    lines = [f"bag: {summary['bag']}",
             f"{'joint':<10}{'rms error [rad]':>18}{'max error [rad]':>18}{'peak effort':>20}"]
    for name, row in summary['joints'].items():
        lines.append(f"{name:<10}{_cell(row['rms_error'], '.5f'):>18}"
                     f"{_cell(row['max_error'], '.5f'):>18}{_cell(row['effort_peak'], '.3f'):>20}")
    loop = summary['loop']
    sps = loop['steps_per_second']
    rtf = loop['realtime_factor']
    lines.append(f"ticks: {loop['ticks']}   steps/s: {sps:.0f}   real-time factor: "
                 f"{_cell(rtf, '.3f')}" if sps else f"ticks: {loop['ticks']}")
    rt = loop.get('realtime')
    if rt:
        lines.append(f"realtime: deadline misses {rt.get('deadline_misses', 0):.0f}, "
                     f"periods on time {100 * rt.get('periods_on_time', 0):.2f} %, "
                     f"achieved {rt.get('achieved_rate_hz', 0):.1f} Hz, period p50/p99/max "
                     f"{rt.get('period_p50_us', 0):.0f}/{rt.get('period_p99_us', 0):.0f}/"
                     f"{rt.get('period_max_us', 0):.0f} us")
        granted = [str(rt[key]) if not str(rt[key]).startswith('not ') else f'{key} {rt[key]}'
                   for key in SCHEDULING_KEYS if key in rt]
        if granted:
            lines.append('realtime scheduling: ' + '; '.join(granted))
    return '\n'.join(lines)
