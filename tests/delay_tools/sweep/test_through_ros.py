"""``--through-ros``: sampled sweep points re-run through the real ROS graph (lockstep, the
launcher's four processes) equal the batch result bit for bit."""

from __future__ import annotations

import pytest

from delay_tools.loop.scenario import default_scenario
from delay_tools.sweep.engine import run_sweep
from delay_tools.sweep.grid import parse_axis
from delay_tools.sweep.report import finish

pytest.importorskip('pyarrow')
pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]


def test_sampled_points_through_the_graph_equal_the_batch(tmp_path) -> None:
    base = default_scenario().replace(duration=0.5)
    outcome = run_sweep(base, [parse_axis('delay=0.03,0.1'), parse_axis('kp=9,25')],
                        tmp_path / 'sw', workers=1, progress=False)
    report = finish(outcome, base, through_ros=2)
    check = report['through_ros']
    assert check['failed'] == []
    assert check['points'] == 2
    assert [c['engine'] for c in check['checked']] == ['batch', 'batch']
    assert check['max_deviation'] == 0.0
    assert report['map'] is not None and (tmp_path / 'sw' / 'map.png').stat().st_size > 1000
