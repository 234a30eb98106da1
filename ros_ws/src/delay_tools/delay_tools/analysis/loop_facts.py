"""Loop facts of a recorded run: ticks, sample period, real-time factor, stalls, plant report.

**Lockstep stalls**: ticks whose ``/joint_states`` reached the recorder more than
``max(10 x median gap, 5 ms)`` of wall time after the previous tick's.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from delay_tools.analysis.align import NS_PER_S
from delay_tools.bags.signals import parse_json_value

if TYPE_CHECKING:
    from delay_tools.analysis.align import Run
    from delay_tools.bags.signals import RunSignals

__all__ = ['STALL_FACTOR', 'STALL_MIN_S', 'loop_facts']

STALL_FACTOR = 10.0
STALL_MIN_S = 0.005


def loop_facts(signals: RunSignals, run: Run) -> dict[str, Any]:
    """Ticks, sample period, real-time factor, stalls and the plant's own report.

    ``realtime_factor`` = the plant's sim_seconds / wall_seconds from ``/diagnostics`` when it is
    recorded (``realtime_factor_source`` says which), else the stamp span over the recorder's
    receive-time span of ``/joint_states``.
    """
    diag = signals.plant_diagnostics
    stamps = run.stamp_ns
    dt = run.dt
    span = float(stamps[-1] - stamps[0]) / NS_PER_S if len(stamps) else 0.0
    ticks = int(diag['ticks_published']) if 'ticks_published' in diag else len(stamps)
    facts: dict[str, Any] = {
        'ticks': ticks,
        'samples': len(stamps),
        'dt': dt,
        'rate_hz': 1.0 / dt if dt else None,
        'duration': span,
        'start_stamp_s': float(stamps[0]) / NS_PER_S if len(stamps) else None,
        'duplicate_stamps': run.duplicate_stamps,
    }
    wall = _num(diag.get('wall_seconds'))
    sim = _num(diag.get('sim_seconds'))
    if wall and wall > 0 and sim is not None:
        facts.update(wall_seconds=wall, sim_seconds=sim, realtime_factor=sim / wall,
                     steps_per_second=ticks / wall, realtime_factor_source='plant diagnostics')
    else:
        log_span = float(run.log_time_ns[-1] - run.log_time_ns[0]) / NS_PER_S if len(stamps) > 1 \
            else 0.0
        facts.update(wall_seconds=log_span or None, sim_seconds=span,
                     realtime_factor=span / log_span if log_span > 0 else None,
                     steps_per_second=(len(stamps) - 1) / log_span if log_span > 0 else None,
                     realtime_factor_source='recorder receive times')
    if dt and len(stamps) > 1:
        steps = np.rint(np.diff(stamps) / (dt * NS_PER_S)).astype(np.int64)
        facts['missing_ticks'] = int(np.sum(np.maximum(steps - 1, 0)))
    else:
        facts['missing_ticks'] = 0
    gaps = np.diff(run.log_time_ns) / NS_PER_S if len(stamps) > 1 else np.zeros(0)
    if len(gaps):
        median = float(np.median(gaps))
        threshold = max(STALL_FACTOR * median, STALL_MIN_S)
        stalls = gaps > threshold
        facts['stalls'] = {'count': int(stalls.sum()), 'threshold_s': threshold,
                           'longest_gap_s': float(gaps.max()), 'median_gap_s': median,
                           'stalled_seconds': float(gaps[stalls].sum()),
                           'clock': 'wall (recorder receive times)'}
    else:
        facts['stalls'] = {'count': 0, 'threshold_s': None, 'longest_gap_s': None,
                           'median_gap_s': None, 'stalled_seconds': 0.0,
                           'clock': 'wall (recorder receive times)'}
    facts['commands_rejected'] = int(diag['commands_rejected']) if 'commands_rejected' in diag \
        else None
    facts['plant_status'] = diag.get('message')
    check = signals.metadata.get('delay_loop_check', {})
    facts['count_check_ok'] = parse_json_value(check.get('ok')) if check else None
    return facts


def _num(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None
