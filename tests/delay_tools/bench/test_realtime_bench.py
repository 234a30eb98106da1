"""The realtime floor of ``bench``: the plant's pacing loop in a process of its own."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from delay_tools.bench.pacing import pace
from delay_tools.bench.realtime import realtime_cases, score
from delay_tools.launch.launcher import child_environment

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]


def test_pacing_floor_process_steps_every_period_and_reports_its_scheduling() -> None:
    out = subprocess.run([sys.executable, '-m', 'delay_tools.bench.pacing', '--rate', '500',
                          '--seconds', '0.5'], env=child_environment(), capture_output=True,
                         text=True, timeout=60, check=True).stdout
    result = json.loads(out.strip().splitlines()[-1])
    assert result['steps'] == 250 and result['rate_hz'] == 500.0
    assert 0.0 <= result['periods_on_time'] <= 1.0 and result['period_p50_us'] > 0
    assert 0 <= result['deadline_misses'] <= 250
    for key in ('realtime_priority', 'cpu_dma_latency'):  # granted, or why not
        assert result[key].startswith(('SCHED_FIFO 50', 'cpu_dma_latency 0 us', 'not granted'))


def test_pace_refuses_a_bad_rate() -> None:
    with pytest.raises(ValueError, match='rate_hz'):
        pace(0.0, 1.0)


def test_score_checks_the_targets_and_names_the_cases() -> None:
    ok = score({'periods_on_time': 0.9995, 'achieved_rate_hz': 1003.0}, 1000.0)
    assert ok['meets_on_time'] and ok['meets_rate']
    bad = score({'periods_on_time': 0.998, 'achieved_rate_hz': 1006.0}, 1000.0)
    assert not bad['meets_on_time'] and not bad['meets_rate']
    assert not score({}, 1000.0)['meets_on_time']
    assert list(realtime_cases([1000.0, 2000.0], 60.0)) == [
        'realtime_graph_1000hz', 'realtime_floor_1000hz', 'realtime_graph_2000hz',
        'realtime_floor_2000hz']


def test_a_failing_case_is_reported_and_the_other_figures_are_kept(monkeypatch, capsys) -> None:
    import delay_tools.bench.graph as graph
    from delay_tools.cli.main import main

    def boom(steps: int) -> float:
        raise RuntimeError('multi-process graph failed: plant exited 1')

    monkeypatch.setattr(graph, 'bench_cases', lambda: {'boom': boom, 'steady': lambda n: 42.0})
    code = main(['bench', '--cases', 'boom,steady', '--repeats', '2', '--realtime-seconds', '0',
                 '--json'])
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert code == 1
    assert report['failed_cases'] == ['boom (repeat 1)', 'boom (repeat 2)']
    assert report['figures']['steady']['samples'] == [42.0, 42.0] and 'boom' not in report['figures']
    assert 'plant exited 1' in captured.err
