"""The analysis of one short real run (four nodes in this process over DDS, recorded bag)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from graph_harness import record_run

from delay_tools.analysis.analyze import analyze_bag
from delay_tools.loop.scenario import Scenario
from delay_tools.loop.simulator import simulate

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

SCENARIO = Scenario(duration=1.0, delay=0.05)
TICKS = SCENARIO.ticks + 1  # 1001
DELAY_TICKS = 50  # d / dt


@pytest.fixture(scope='module')
def graph_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_run(SCENARIO, tmp_path_factory.mktemp('analysis_graph') / 'run')


def test_measured_delays_equal_the_relay_delay_exactly(graph_bag: Path) -> None:
    delay = analyze_bag(graph_bag).summary['delay']
    # Ticks 0..49 release the first sample before it is due (initial history, excluded);
    # tick 50 releases it as due (delay d), and every tick k > 50 the sample of tick k - 50.
    assert delay['history_releases'] == DELAY_TICKS
    assert delay['count'] == TICKS - DELAY_TICKS
    assert (delay['mean'], delay['p50'], delay['p95'], delay['max'], delay['min']) == \
        (0.05, 0.05, 0.05, 0.05, 0.05)
    assert (delay['dropped'], delay['reorderings'], delay['repeats']) == (0, 0, 0)
    assert delay['in_flight'] == DELAY_TICKS  # the last 50 samples were never due
    wall = delay['wall']['receipt']
    assert wall['mean'] is not None and wall['mean'] > 0  # wall clock, reported apart


def test_metrics_match_the_offline_simulation(graph_bag: Path) -> None:
    summary = analyze_bag(graph_bag).summary
    assert summary['verdict']['verdict'] == 'stable', summary['verdict']
    loop = summary['loop']
    assert (loop['ticks'], loop['dt']) == (TICKS, 0.001)
    assert loop['realtime_factor'] > 0 and loop['realtime_factor_source'] == 'plant diagnostics'
    assert loop['missing_ticks'] == 0 and loop['commands_rejected'] == 0
    sim = simulate(SCENARIO)
    err = sim.tracking_error
    final = sim.stamp_ns >= 800_000_000  # the last 20 % of 1 s
    for j, name in enumerate(sim.joint_names):
        row = summary['joints'][name]
        assert row['rms_error'] == pytest.approx(np.sqrt(np.mean(err[:, j] ** 2)), abs=1e-9)
        assert row['max_error'] == pytest.approx(np.max(np.abs(err[:, j])), abs=1e-9)
        assert row['final_rms_error'] == pytest.approx(
            np.sqrt(np.mean(err[final, j] ** 2)), abs=1e-9)
        assert row['effort_peak'] == pytest.approx(np.max(np.abs(sim.applied_effort[:, j])),
                                                   abs=1e-9)
        assert row['effort_rms'] == pytest.approx(
            np.sqrt(np.mean(sim.applied_effort[:, j] ** 2)), abs=1e-9)


def test_cli_json_through_a_subprocess(graph_bag: Path) -> None:
    cmd = [sys.executable, '-m', 'delay_tools', 'analyze', str(graph_bag), '--json']
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    if proc.returncode == 2 and 'invalid choice' in proc.stderr:
        # cli.py does not have the subcommand yet: the module's own entry point.
        cmd[2] = 'delay_tools.cli.analyze'
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)  # exactly one JSON object on stdout
    assert set(out['joints']) == {'joint1', 'joint2'}
    assert out['delay']['mean'] == 0.05 and out['delay']['dropped'] == 0
    assert out['loop']['ticks'] == TICKS
    assert out['verdict']['verdict'] == 'stable'
