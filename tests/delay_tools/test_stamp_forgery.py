"""One forged message never stalls the loop (issue 12, class 2): live graph, both modes.

Plant, relay and controller run in one process over real DDS; a separate forger node publishes
ONE JointState stamped 2^31 s (about 68 years) ahead on each loop input: ``/joint_states`` (the
relay's), ``/joint_states/delayed`` (the controller's) and ``/joint_command`` (the plant's). Each
node refuses it against its own clock (``max_stamp_lead``), counts it, and the run completes with
every tick answered (lockstep) or without a watchdog episode (realtime).
"""

from __future__ import annotations

import time

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from delay_controller.controller_node import ControllerNode
from delay_plant.plant_node import PlantNode
from delay_plant.ros_common import loop_qos, stamp_from_ns
from delay_tools.launch.parameters import node_parameters
from delay_tools.loop.scenario import Scenario
from delay_tools.relay_node import RelayNode

pytestmark = [pytest.mark.graph, pytest.mark.timeout(180)]

FORGED_NS = (2**31 - 1) * 10**9  # 68 years after t = 0 (the largest int32 seconds)
TOPICS = ('/joint_states', '/joint_states/delayed', '/joint_command')


def forged(topic: str, stamp_ns: int = FORGED_NS) -> JointState:
    msg = JointState(name=['joint1', 'joint2'], position=[3.0, 3.0], velocity=[0.0, 0.0])
    if topic == '/joint_command':
        msg = JointState(name=['joint1', 'joint2'], effort=[40.0, -40.0])
    msg.header.stamp = stamp_from_ns(stamp_ns)
    return msg


def run_forged(context, mode: str, tmp_path, *, stamps: tuple[int, ...] = (FORGED_NS,),
               forge_at_tick: int = 20) -> dict:
    scenario = Scenario(duration=1.0, rate_hz=100.0, delay=0.1)
    params = node_parameters(scenario, tmp_path / 'bag', mode=mode, record=False)
    nodes = {
        'plant': PlantNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params['plant'].items()]),
        'relay': RelayNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params['relay'].items()]),
        'controller': ControllerNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params['controller'].items()]),
    }
    import rclpy
    forger = rclpy.create_node('forger', context=context)
    pubs = {t: forger.create_publisher(JointState, t, loop_qos()) for t in TOPICS}
    executor = SingleThreadedExecutor(context=context)
    for node in (*nodes.values(), forger):
        executor.add_node(node)
    plant = nodes['plant']
    sent = False
    end = time.monotonic() + 120.0
    try:
        while not plant.finished.done():
            assert time.monotonic() < end, 'the run did not finish'
            if not sent and plant.tick >= forge_at_tick:
                for topic, pub in pubs.items():
                    for stamp_ns in stamps:
                        pub.publish(forged(topic, stamp_ns))
                sent = True
            executor.spin_once(timeout_sec=0.01)
        # the controller's answers to the last ticks and the counters settle
        settle = time.monotonic() + 2.0
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        for node in (*nodes.values(), forger):
            node.destroy_node()
    assert sent
    return nodes


def test_lockstep_forged_stamps_are_refused_and_the_run_completes(ros_context, tmp_path) -> None:
    # 68 years ahead, and the same seconds wrapped negative (int32 sec): one message each
    nodes = run_forged(ros_context, 'lockstep', tmp_path, stamps=(FORGED_NS, -FORGED_NS))
    plant, relay, ctrl = nodes['plant'], nodes['relay'], nodes['controller']
    assert plant.finished.result() is True, plant.error
    assert plant.published == 101 and plant.tick == 100  # every tick answered, none lost
    assert relay.stamp_rejected == 2 and relay.rejected == 2 and relay.relayed == 101
    assert ctrl.stamp_rejected == 2 and ctrl.answered == 101 and ctrl.stopped is None
    assert plant.protocol.stamps_rejected == 2 and plant.rejected == 2


def test_realtime_forged_stamps_are_refused_and_the_loop_keeps_running(ros_context,
                                                                       tmp_path) -> None:
    nodes = run_forged(ros_context, 'realtime', tmp_path)
    plant, relay, ctrl = nodes['plant'], nodes['relay'], nodes['controller']
    assert plant.finished.result() is True, plant.error
    assert relay.stamp_rejected == 1 and ctrl.stamp_rejected == 1
    assert plant.protocol.stamps_rejected == 1
    # Before the fix every real sample after the forged one was refused and the watchdog held
    # the safe effort for the rest of the run; now the loop never goes silent.
    assert plant.watchdog_episodes == 0 and plant.watchdog_ticks == 0
    assert relay.rejected == 1  # only the forged one: no real sample refused
    assert relay.relayed >= 90  # the samples due within the 1 s run (+ initial history)
    assert ctrl.answered >= 90
