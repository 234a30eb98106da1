"""The Gomez loop through the ROS graph: DC-motor joints, chirp-noisy sensor, delay-based and PD."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from graph_harness import run_graph

from delay_controller.errors import LawError
from delay_controller.registry import make_law
from delay_plant.models import make_model
from delay_tools.bags.signals import load_signals
from delay_tools.loop.scenario import Scenario
from delay_tools.loop.simulator import simulate

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

NOISE = {'kind': 'chirp', 'amplitude': 0.03, 'f0': 1.0, 'f1': 100.0, 'windows': [[1.2, 1.6]]}


def scenario(controller: str) -> Scenario:
    return Scenario(model='motor_joints', controller=controller, duration=2.0, delay=0.0,
                    effort_limit=(1e4, 1e4), model_params={'disturbance': 'sin10'}, noise=NOISE)


@pytest.mark.parametrize('controller', ['delay_based', 'pd'])
def test_joint_laws_through_the_graph_equal_the_simulator(controller, tmp_path: Path,
                                                          ros_context) -> None:
    scn = scenario(controller)
    nodes = run_graph(ros_context, scn, tmp_path / controller)
    assert nodes['plant'].finished.result() is True, nodes['plant'].error
    assert nodes['recorder'].check['ok'], nodes['recorder'].check
    sim = simulate(scn)
    signals = load_signals(tmp_path / controller)
    measured = signals.series['/joint_states']
    truth = signals.series['/joint_states/true']
    np.testing.assert_allclose(truth.position, sim.true_position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(measured.position, sim.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(signals.series['/joint_command'].effort, sim.command, rtol=0,
                               atol=1e-9)
    # The sensor adds the chirp inside the window only, the same on every joint.
    t = measured.stamp_ns * 1e-9
    noise = measured.position - truth.position
    inside = (t >= 1.2) & (t < 1.6)
    assert np.max(np.abs(noise[~inside])) == 0.0
    assert 0.029 < np.max(np.abs(noise[inside])) <= 0.03
    np.testing.assert_allclose(noise[:, 0], noise[:, 1], rtol=0, atol=1e-15)


def test_delay_based_h_must_be_a_multiple_of_the_period() -> None:
    model = make_model('motor_joints')
    with pytest.raises(LawError, match='not a multiple'):
        make_law('delay_based', model, {'h': 0.1005, 'rate_hz': 1000.0})
    with pytest.raises(LawError, match='needs the motor_joints model'):
        make_law('delay_based', make_model('arm2dof'), {})
