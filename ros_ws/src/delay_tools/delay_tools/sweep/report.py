"""The end of a sweep: ``map.png``, the ``--through-ros`` check, and the ``--json`` object."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from delay_tools.errors import DelayToolsError
from delay_tools.loop.batch import simulate_batch, unbatchable_reason
from delay_tools.loop.scenario import Scenario
from delay_tools.loop.simulator import SimulationResult, simulate
from delay_tools.sweep.engine import SweepOutcome
from delay_tools.sweep.stability_map import write_map

__all__ = ['check_through_ros', 'finish']


def _offline(scenario: Scenario) -> tuple[SimulationResult, str]:
    if unbatchable_reason(scenario) is None:
        return simulate_batch([scenario]).result(0), 'batch'
    return simulate(scenario), 'single'


def check_through_ros(outcome: SweepOutcome, count: int, *, root: Path | None = None) -> dict[str, Any]:
    """Re-run ``count`` evenly spaced rows through the ROS graph (lockstep, the launcher) and
    compare each bag's aligned signals with the offline (batch) result.

    Returns:
        ``points`` checked, ``max_deviation`` (largest |difference| of position, velocity,
        effort and command over every tick, rad / rad/s / N m), per point ``deviation``, and
        ``failed`` (launches that did not finish).
    """
    from delay_tools.analysis.align import align
    from delay_tools.bags.signals import load_signals
    from delay_tools.launch.launcher import launch
    rows = outcome.rows
    picks = sorted({int(round(i)) for i in np.linspace(0, len(rows) - 1, min(count, len(rows)))})
    checked = []
    failed = []
    base = Path(root) if root is not None else outcome.out / 'ros'
    base.mkdir(parents=True, exist_ok=True)
    for i in picks:
        row = rows[i]
        scenario = Scenario.from_dict(json.loads(row['scenario']))
        bag = Path(tempfile.mkdtemp(prefix=f"{row['key']}_", dir=base)) / 'bag'
        result = launch(scenario, bag, overwrite=True)
        try:
            run = align(load_signals(bag))
        except DelayToolsError as exc:
            failed.append({'key': row['key'], 'reason': f'{result.failed or "launch"}: {exc}'})
            continue
        # the launcher may report a node as "early" when the recorder closes a complete bag
        # before the plant's process has exited: a bag with every tick is still compared
        if len(run.stamp_ns) != scenario.ticks + 1:
            failed.append({'key': row['key'], 'reason': result.failed or
                           f'{len(run.stamp_ns)} of {scenario.ticks + 1} ticks recorded'})
            continue
        offline, engine = _offline(scenario)
        deviation = max(float(np.max(np.abs(a - b))) for a, b in (
            (run.position, offline.position), (run.velocity, offline.velocity),
            (run.effort, offline.applied_effort), (run.command, offline.command)))
        checked.append({'key': row['key'], 'params': json.loads(row['point']),
                        'engine': engine, 'deviation': deviation})
    return {'points': len(checked), 'failed': failed,
            'max_deviation': max((c['deviation'] for c in checked), default=None),
            'checked': checked}


def finish(outcome: SweepOutcome, scenario: Scenario, *, through_ros: int = 0) -> dict[str, Any]:
    """Write ``map.png`` (2-D grids), run the ``--through-ros`` check, and return the ``--json``
    object: ``points``, ``stable``, ``boundary``, ``engine``, ``seconds``,
    ``scenario_steps_per_second``, ``out`` (and ``rows``, ``row_engines``, ``map``,
    ``through_ros``)."""
    summary = outcome.summary
    kd = scenario.controller_params.get('kd')
    base_kd = float(np.atleast_1d(kd)[0]) if kd is not None else None
    drawn = write_map(outcome.out / 'map.png', outcome.axes, summary['point_table'],
                      outcome.metric, controller=scenario.controller, base_kd=base_kd)
    report = {key: summary[key] for key in ('points', 'rows', 'stable', 'boundary', 'engine',
                                            'row_engines', 'fallback_reasons', 'seconds',
                                            'scenario_steps_per_second', 'resumed_rows')}
    report['out'] = str(outcome.out)
    report['map'] = None if drawn is None else str(outcome.out / 'map.png')
    if drawn is not None:
        report['margin'] = drawn['margin']
    if through_ros:
        report['through_ros'] = check_through_ros(outcome, through_ros)
    return report
