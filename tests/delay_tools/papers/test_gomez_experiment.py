"""The Gomez noise experiment reproduces the paper's qualitative claim, with numbers.

Claim (Sec. 3, Figs. 1-2): with chirp-noisy positions both controllers track similarly, but the
PD's control signal is over-amplified by the noise while the delay-based controller's is not.
Ratios below were measured (lockstep is deterministic: ROS graph == offline simulator to 1e-9);
the tolerances only absorb floating-point differences.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from graph_harness import run_graph

from delay_tools.papers.gomez_experiment import (
    CONTROLLERS,
    compare,
    experiment_scenario,
    run_metrics,
    series_from_bag,
    series_from_simulation,
)

pytestmark = [pytest.mark.graph, pytest.mark.timeout(400)]

DURATION = 3.5  # one noise window (2-3 s) during the cruise phase
MEASURED = {  # feedback-voltage RMS ratio PD / delay-based inside the noise span
    'joint1': 201.94, 'joint2': 87.02,
}


@pytest.fixture(scope='module')
def graph_result(tmp_path_factory):
    import rclpy
    out = tmp_path_factory.mktemp('gomez')
    metrics = {}
    series = {}
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        for controller in CONTROLLERS:
            scenario = experiment_scenario(controller, duration=DURATION)
            nodes = run_graph(context, scenario, out / controller)
            assert nodes['plant'].finished.result() is True, nodes['plant'].error
            series[controller] = series_from_bag(out / controller)
            metrics[controller] = run_metrics(series[controller], scenario)
    finally:
        rclpy.try_shutdown(context=context)
    return compare(metrics), series


def test_graph_runs_equal_the_offline_simulation(graph_result) -> None:
    _, series = graph_result
    for controller in CONTROLLERS:
        sim = series_from_simulation(experiment_scenario(controller, duration=DURATION))
        np.testing.assert_allclose(series[controller].true_position, sim.true_position,
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(series[controller].voltage, sim.voltage, rtol=0, atol=1e-9)


def test_similar_tracking(graph_result) -> None:
    result, _ = graph_result
    for joint, row in result.items():
        db, pd = row['tracking_rms']['delay_based'], row['tracking_rms']['pd']
        assert db < 2e-3 and pd < 2e-3, (joint, db, pd)   # both track to ~1 mrad
        assert 0.5 < db / pd < 2.0, (joint, db, pd)        # and within a factor 2 of each other


def test_pd_feedback_voltage_is_amplified_by_the_noise_many_times_more(graph_result) -> None:
    result, _ = graph_result
    for joint, ratio in MEASURED.items():
        row = result[joint]
        assert row['feedback_voltage_rms_ratio_noise'] == pytest.approx(ratio, rel=1e-3)
        assert row['voltage_rms_ratio_noise'] > 3.0         # the total voltage too
        assert row['feedback_voltage_rms_ratio_quiet'] < 1.0  # without noise PD is not worse
        assert row['voltage_peak_ratio_noise'] > 5.0         # measured: 8.4 and 34.5


def test_experiment_command_offline_json(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, '-m', 'delay_tools', 'experiment', 'gomez',
                           '--offline', '--duration', str(DURATION), '--out', str(tmp_path),
                           '--json'], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result['source'] == 'offline_simulator'
    assert result['joints']['joint1']['feedback_voltage_rms_ratio_noise'] == \
        pytest.approx(MEASURED['joint1'], rel=1e-3)
    assert all(Path(p).stat().st_size > 20_000 for p in result['figures'])
