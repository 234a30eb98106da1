"""A law whose every command is absurd (K = 1e308) is reported as such, not as "silent"."""

from __future__ import annotations

import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from delay_controller.controller_node import ControllerNode
from delay_plant.plant_node import PlantNode
from delay_tools.launch.parameters import node_parameters
from delay_tools.loop.scenario import Scenario
from delay_tools.relay_node import RelayNode

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]


def test_k_1e308_names_the_refused_command(ros_context, tmp_path) -> None:
    scenario = Scenario(controller='joint_feedforward', duration=0.5, rate_hz=100.0, delay=0.0,
                        controller_params={'K': [-1e308, -1e308]})
    params = node_parameters(scenario, tmp_path / 'bag', record=False)
    params['plant']['command_timeout'] = 2.0
    nodes = [cls(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params[name].items()])
        for name, cls in (('plant', PlantNode), ('relay', RelayNode),
                          ('controller', ControllerNode))]
    plant = nodes[0]
    executor = SingleThreadedExecutor(context=ros_context)
    for node in nodes:
        executor.add_node(node)
    end = time.monotonic() + 60
    try:
        while not plant.finished.done():
            assert time.monotonic() < end
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
    assert plant.finished.result() is False
    assert 'no /joint_command for tick 0' in plant.error
    assert 'commands refused so far; the last: /joint_command effort' in plant.error
    assert 'not finite' in plant.error or 'max_abs_command' in plant.error
