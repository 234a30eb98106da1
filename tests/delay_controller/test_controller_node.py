"""The controller's lockstep pairing does not depend on delivery order (callbacks driven
directly in every interleaving, bursts included) and refuses an impossible pairing."""

from __future__ import annotations

import itertools

import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delay_controller.controller_node import ControllerNode
from delay_plant.ros_common import stamp_from_ns

MS = 1_000_000


def clock(k: int) -> Clock:
    return Clock(clock=stamp_from_ns(k * MS))


def delayed(stamp_k: int) -> JointState:
    msg = JointState(name=['joint1', 'joint2'], position=[0.01 * stamp_k, 0.0],
                     velocity=[0.0, 0.0])
    msg.header.stamp = stamp_from_ns(stamp_k * MS)
    return msg


def run_order(node: ControllerNode, events: list[tuple[str, int]]) -> list[tuple[int, int]]:
    answered: list[tuple[int, int]] = []
    node._answer = lambda t_ns, sample: answered.append((t_ns, sample.stamp_ns))  # record only
    node.ready = True
    for kind, k in events:
        if kind == 'clock':
            node._on_clock(clock(k))
        else:
            node._on_delayed(delayed(max(k - 3, 0)))  # the relay's output for tick k (d = 3)
    return answered


def test_every_interleaving_gives_the_same_pairs(ros_context) -> None:
    ticks = 4
    clocks = [('clock', k) for k in range(ticks)]
    states = [('state', k) for k in range(ticks)]
    expected = [(k * MS, max(k - 3, 0) * MS) for k in range(ticks)]
    orders = set()
    # every merge of the two in-order streams (what DDS may deliver), bursts included
    for positions in itertools.combinations(range(2 * ticks), ticks):
        events, ci, si = [], 0, 0
        for i in range(2 * ticks):
            if i in positions:
                events.append(clocks[ci])
                ci += 1
            else:
                events.append(states[si])
                si += 1
        orders.add(tuple(events))
        node = ControllerNode(context=ros_context)
        try:
            assert run_order(node, events) == expected, events
        finally:
            node.destroy_node()
    assert len(orders) == 70  # C(8, 4) interleavings


def test_a_sample_newer_than_its_tick_stops_the_controller(ros_context) -> None:
    node = ControllerNode(context=ros_context)
    try:
        answered = run_order(node, [('clock', 0)])
        node._on_delayed(delayed(5))  # stamped 5 ms, paired with tick 0: a second relay?
        assert answered == [] and node.stopped is not None
        assert 'pairing broken' in node.stopped
    finally:
        node.destroy_node()


def test_parameters_of_another_law_are_refused(ros_context) -> None:
    from delay_controller.errors import ControllerError
    with pytest.raises(ControllerError, match='does not apply'):
        ControllerNode(context=ros_context, parameter_overrides=[Parameter('k1', value=[1.0, 1.0])])
