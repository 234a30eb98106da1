"""The plant node refuses malformed commands with a logged reason and keeps waiting (real DDS)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from delay_plant.plant_node import PlantNode
from delay_plant.ros_common import loop_qos, stamp_from_ns

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]


def _command(names, effort, t_ns=0) -> JointState:
    msg = JointState(name=names, effort=effort)
    msg.header.stamp = stamp_from_ns(t_ns)
    return msg


def test_malformed_commands_are_refused_and_a_valid_one_is_applied(ros_context) -> None:
    import rclpy
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('duration', value=0.002), Parameter('min_clock_subscribers', value=0),
        Parameter('command_timeout', value=30.0)])
    peer = rclpy.create_node('test_peer', context=ros_context)
    states: list[JointState] = []
    peer.create_subscription(JointState, '/joint_states', states.append, loop_qos())
    pub = peer.create_publisher(JointState, '/joint_command', loop_qos())
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(peer)

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        end = time.monotonic() + 30
        while not states and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert len(states) == 1 and states[0].header.stamp.nanosec == 0
        bad = [
            _command(['joint1'], [1.0]),                          # too few entries
            _command(['joint1', 'joint2'], [1.0, 2.0, 3.0]),      # too many entries
            _command(['joint1', 'elbow'], [1.0, 2.0]),            # wrong names
            _command([], [1.0, 2.0]),                              # no names
            _command(['joint1', 'joint2'], [math.nan, 0.0]),      # NaN
            _command(['joint1', 'joint2'], [math.inf, 0.0]),      # inf
        ]
        for msg in bad:
            pub.publish(msg)
        spin_for(0.5)
        assert plant.rejected == len(bad)
        assert plant.tick == 0 and len(states) == 1  # nothing was applied, still waiting
        assert not plant.finished.done()
        # Joint order may differ from the model's: the plant reorders by name.
        pub.publish(_command(['joint2', 'joint1'], [0.0, 15.0]))
        spin_for(0.5)
        assert plant.tick == 1 and len(states) == 2
        assert list(plant.applied) == [15.0, 0.0]
        assert list(states[1].effort) == [15.0, 0.0]
        assert states[1].velocity[0] > 0  # 15 N m beats the 9.8 N m of gravity at q = 0
    finally:
        executor.shutdown()
        plant.destroy_node()
        peer.destroy_node()


def test_command_for_the_wrong_tick_is_refused_and_the_run_goes_on(ros_context) -> None:
    import rclpy
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('duration', value=1.0), Parameter('min_clock_subscribers', value=0)])
    peer = rclpy.create_node('test_peer2', context=ros_context)
    states: list[JointState] = []
    peer.create_subscription(JointState, '/joint_states', states.append, loop_qos())
    pub = peer.create_publisher(JointState, '/joint_command', loop_qos())
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(peer)
    try:
        end = time.monotonic() + 30
        while not states and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        pub.publish(_command(['joint1', 'joint2'], [0.0, 0.0], t_ns=5_000_000))
        while plant.rejected < 1 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        # one forged or replayed command cannot stop the run: refused, counted, logged
        assert plant.rejected == 1 and plant.tick == 0 and not plant.finished.done()
        pub.publish(_command(['joint1', 'joint2'], [0.0, 0.0], t_ns=0))  # tick 0's answer
        while len(states) < 2 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert plant.tick == 1 and len(states) == 2 and not plant.finished.done()
    finally:
        executor.shutdown()
        plant.destroy_node()
        peer.destroy_node()


def test_silent_controller_is_named_after_the_timeout(ros_context) -> None:
    import rclpy
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('duration', value=1.0), Parameter('min_clock_subscribers', value=0),
        Parameter('command_timeout', value=0.3)])
    peer = rclpy.create_node('test_peer3', context=ros_context)
    peer.create_subscription(JointState, '/joint_states', lambda m: None, loop_qos())
    pub = peer.create_publisher(JointState, '/joint_command', loop_qos())  # noqa: F841
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(peer)
    try:
        executor.spin_until_future_complete(plant.finished, timeout_sec=30)
        assert plant.finished.result() is False
        assert 'no /joint_command for tick 0' in plant.error
        assert 'is silent' in plant.error and 'the relay (no samples released' in plant.error
    finally:
        executor.shutdown()
        plant.destroy_node()
        peer.destroy_node()


def test_ros2_control_style_effort_array_is_length_checked_and_applied(ros_context) -> None:
    import rclpy
    from std_msgs.msg import Float64MultiArray
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('duration', value=0.002), Parameter('min_clock_subscribers', value=0),
        Parameter('effort_joint_order', value=['joint2', 'joint1']),
        Parameter('command_source', value='effort_controller')])
    peer = rclpy.create_node('test_peer4', context=ros_context)
    states: list[JointState] = []
    peer.create_subscription(JointState, '/joint_states', states.append, loop_qos())
    pub = peer.create_publisher(Float64MultiArray, '/effort_controller/commands', loop_qos())
    stray = peer.create_publisher(JointState, '/joint_command', loop_qos())
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(peer)

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        end = time.monotonic() + 30
        while not states and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        pub.publish(Float64MultiArray(data=[1.0, 2.0, 3.0]))
        pub.publish(Float64MultiArray(data=[math.nan, 2.0]))
        stray.publish(_command(['joint1', 'joint2'], [1.0, 1.0]))  # not this run's source
        spin_for(0.5)
        assert plant.rejected == 3 and plant.tick == 0
        pub.publish(Float64MultiArray(data=[-1.0, 12.0]))  # joint2, joint1
        spin_for(0.5)
        assert plant.tick == 1
        assert list(plant.applied) == [12.0, -1.0]
    finally:
        executor.shutdown()
        plant.destroy_node()
        peer.destroy_node()


def test_realtime_watchdog_applies_gravity_compensation_once_commands_stop(ros_context) -> None:
    import rclpy

    from delay_plant import arm2dof
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime'), Parameter('rate_hz', value=200.0),
        Parameter('duration', value=1.5), Parameter('min_clock_subscribers', value=0),
        Parameter('watchdog_periods', value=20), Parameter('safe_effort', value='gravity')])
    peer = rclpy.create_node('test_peer5', context=ros_context)
    states: list[JointState] = []
    peer.create_subscription(JointState, '/joint_states', states.append, loop_qos())
    pub = peer.create_publisher(JointState, '/joint_command', loop_qos())
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(plant)
    executor.add_node(peer)
    sent = 0
    try:
        end = time.monotonic() + 30
        while not plant.finished.done() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.002)
            if states and sent < 40 and len(states) > sent:   # answer the first 40 ticks
                pub.publish(_command(['joint1', 'joint2'], [1.0, 1.0]))
                sent += 1
        assert plant.finished.result() is True
        assert plant.watchdog_episodes == 1
        assert plant.watchdog_ticks > 150
        # the last published effort is the gravity torque of the previous state
        last, before = states[-1], states[-2]
        expected = arm2dof.gravity_torque(plant.model.params, list(before.position))
        np.testing.assert_allclose(list(last.effort), expected, rtol=1e-9)
        stats = plant.period_statistics()
        assert 100 < stats['achieved_rate_hz'] < 260
    finally:
        executor.shutdown()
        plant.destroy_node()
        peer.destroy_node()
