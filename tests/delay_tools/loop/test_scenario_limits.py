"""One set of limits: the scenario schema, the plant's and the relay's ROS descriptors agree."""

from __future__ import annotations

import pytest
from rclpy.parameter import Parameter

from delay_plant.limits import PLANT_LIMITS
from delay_plant.plant_node import PlantNode
from delay_tools.loop.scenario import SCENARIO_FIELDS
from delay_tools.relay_node import RelayNode

pytestmark = pytest.mark.graph


def _range(node, name):
    d = node.describe_parameter(name)
    r = d.floating_point_range or d.integer_range
    return (r[0].from_value, r[0].to_value)


def test_node_descriptors_use_the_schema_limits(ros_context) -> None:
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('startup_timeout', value=0.1)])
    relay = RelayNode(context=ros_context)
    try:
        for name in ('rate_hz', 'substeps', 'duration'):
            assert _range(plant, name) == PLANT_LIMITS[name] == SCENARIO_FIELDS[name].range
        for name in ('noise_amplitude', 'noise_f0', 'noise_f1', 'noise_seed'):
            assert _range(plant, name) == PLANT_LIMITS[name]
        assert _range(relay, 'delay') == SCENARIO_FIELDS['delay'].range == \
            SCENARIO_FIELDS['command_delay'].range
        assert _range(relay, 'seed') == (0, 2**31 - 1)
        for node in (plant, relay):
            assert _range(node, 'max_stamp_lead') == (0.0, 3600.0)
    finally:
        plant.destroy_node()
        relay.destroy_node()
