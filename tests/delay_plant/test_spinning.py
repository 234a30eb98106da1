"""The executor strategies of delay_plant.spinning over real DDS: every message, in order."""

from __future__ import annotations

import time

import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

from delay_plant.errors import PlantError
from delay_plant.ros_common import loop_qos, ns_from_stamp, stamp_from_ns, steady_clock
from delay_plant.spinning import (
    EXECUTOR_ENV,
    STRATEGIES,
    WaitSetSpinner,
    delivers_message_info,
    executor_strategy,
    make_executor,
    spin_until,
)

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]


def test_strategy_from_the_environment(monkeypatch) -> None:
    monkeypatch.delenv(EXECUTOR_ENV, raising=False)
    assert executor_strategy() == 'events'
    monkeypatch.setenv(EXECUTOR_ENV, 'single')
    assert executor_strategy() == 'single' and delivers_message_info()
    assert executor_strategy('waitset') == 'waitset'
    assert not delivers_message_info('events')
    monkeypatch.setenv(EXECUTOR_ENV, 'multi')
    with pytest.raises(PlantError, match='DELAY_LOOP_EXECUTOR'):
        executor_strategy()


@pytest.mark.parametrize('strategy', STRATEGIES)
def test_every_strategy_delivers_every_message_in_order_and_runs_timers(ros_context,
                                                                        strategy) -> None:
    n = 300
    sender = Node('spin_sender', context=ros_context)
    receiver = Node('spin_receiver', context=ros_context)
    pub = sender.create_publisher(JointState, '/spin_test', loop_qos())
    got: list[int] = []
    infos: list[int] = []
    ticks: list[float] = []

    def on_message(msg: JointState) -> None:
        got.append(ns_from_stamp(msg.header.stamp))

    receiver.create_subscription(JointState, '/spin_test', on_message, loop_qos())
    if delivers_message_info(strategy):
        def on_info(msg: JointState, info: dict) -> None:
            infos.append(int(info['source_timestamp']))
        receiver.create_subscription(JointState, '/spin_test', on_info, loop_qos())
    receiver.create_timer(0.01, lambda: ticks.append(time.monotonic()), clock=steady_clock())
    executor = make_executor(context=ros_context, strategy=strategy)
    assert isinstance(executor, WaitSetSpinner) == (strategy == 'waitset')
    executor.add_node(receiver)
    try:
        end = time.monotonic() + 20
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        for k in range(n):
            msg = JointState(name=['joint1'], position=[float(k)])
            msg.header.stamp = stamp_from_ns(k)
            pub.publish(msg)
        want_infos = n if delivers_message_info(strategy) else 0
        spin_until(executor, lambda: len(got) >= n and len(infos) >= want_infos and
                   len(ticks) >= 3 or time.monotonic() > end)
    finally:
        executor.shutdown()
        sender.destroy_node()
        receiver.destroy_node()
    assert got == list(range(n))
    assert len(ticks) >= 3
    if delivers_message_info(strategy):
        assert len(infos) == n and all(t > 0 for t in infos)
