"""The transport floor: the loop's messages over the loop's three hops, with no computation.

``source`` publishes /clock and /joint_states (like the plant), ``forwarder`` republishes the raw
bytes on /joint_states/delayed (like the relay), ``responder`` pairs a tick with a forwarded state and
publishes /reference and /joint_command (like the controller); ``source`` publishes the next tick
when the command arrives. Same QoS, same message types, same sizes as the real graph.

``taker`` is the floor of the recorder: a fourth process subscribed to the five topics that
takes every message (raw bytes and message info) in batches every 5 ms, as the recorder does,
and writes nothing. The source then also waits for it to match.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import deque
from typing import Any, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delay_plant.ros_common import loop_qos, set_ros_environment_defaults, stamp_from_ns, steady_clock
from delay_plant.spinning import STRATEGIES, spin_node_until

NAMES = ['joint1', 'joint2']


class Source(Node):
    """Publishes tick k, waits for the command of tick k, publishes tick k+1 ... ``steps`` times."""

    def __init__(self, steps: int, *, taker: bool = False, **kwargs: Any) -> None:
        super().__init__('pingpong_source', **kwargs)
        self.steps = steps
        #: /clock readers to wait for: the responder (and the taker).
        self.clock_readers = 2 if taker else 1
        self.k = 0
        self.finished: Future = Future()
        self.started = 0.0
        self.elapsed = 0.0
        qos = loop_qos()
        self.clock_pub = self.create_publisher(Clock, '/clock', qos)
        self.state_pub = self.create_publisher(JointState, '/joint_states', qos)
        self.sub = self.create_subscription(JointState, '/joint_command', self._on_command, qos)
        self.timer = self.create_timer(0.01, self._start, clock=steady_clock())

    def _start(self) -> None:
        if self.sub.get_publisher_count() < 1 or \
                self.state_pub.get_subscription_count() < self.clock_readers or \
                self.clock_pub.get_subscription_count() < self.clock_readers:
            return
        self.timer.cancel()
        self.started = time.perf_counter()
        self._publish()

    def _publish(self) -> None:
        stamp = stamp_from_ns(self.k * 1_000_000)
        self.clock_pub.publish(Clock(clock=stamp))
        msg = JointState(name=NAMES, position=[0.1, 0.2], velocity=[0.3, 0.4], effort=[0.5, 0.6])
        msg.header.stamp = stamp
        self.state_pub.publish(msg)

    def _on_command(self, msg: JointState) -> None:
        self.k += 1
        if self.k >= self.steps:
            self.elapsed = time.perf_counter() - self.started
            self.finished.set_result(True)
            return
        self._publish()

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.elapsed if self.elapsed else 0.0


class Forwarder(Node):
    """Republishes the raw bytes of /joint_states on /joint_states/delayed."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pingpong_forwarder', **kwargs)
        qos = loop_qos()
        self.pub = self.create_publisher(JointState, '/joint_states/delayed', qos)
        self.sub = self.create_subscription(JointState, '/joint_states', self.pub.publish, qos,
                                            raw=True)


#: The loop topics a recorder takes, and their types.
TAKEN_TOPICS = (('/clock', Clock), ('/joint_states', JointState),
                ('/joint_states/delayed', JointState), ('/reference', JointState),
                ('/joint_command', JointState))
#: The taker's batch period (the recorder's default ``poll_period``), s.
TAKE_PERIOD = 0.005


class Taker(Node):
    """Subscribes to every loop topic; :meth:`take_all` takes whatever is queued (no callbacks)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pingpong_taker', **kwargs)
        qos = loop_qos()
        self.taken = 0
        self.subs = [self.create_subscription(msg_type, topic, lambda _m: None, qos, raw=True)
                     for topic, msg_type in TAKEN_TOPICS]

    def take_all(self) -> int:
        """Take every queued message; the number taken."""
        taken = 0
        for sub in self.subs:
            while sub.handle.take_message(sub.msg_type, True) is not None:
                taken += 1
        self.taken += taken
        return taken


class Responder(Node):
    """Pairs the n-th /clock with the n-th forwarded state; answers /reference + /joint_command."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pingpong_responder', **kwargs)
        qos = loop_qos()
        self.ticks: deque = deque()
        self.states: deque = deque()
        self.ref_pub = self.create_publisher(JointState, '/reference', qos)
        self.cmd_pub = self.create_publisher(JointState, '/joint_command', qos)
        self.create_subscription(Clock, '/clock', self._on_clock, qos)
        self.create_subscription(JointState, '/joint_states/delayed', self._on_state, qos)

    def _on_clock(self, msg: Clock) -> None:
        self.ticks.append(msg.clock)
        self._drain()

    def _on_state(self, msg: JointState) -> None:
        self.states.append(msg)
        self._drain()

    def _drain(self) -> None:
        while self.ticks and self.states:
            stamp = self.ticks.popleft()
            self.states.popleft()
            ref = JointState(name=NAMES, position=[0.1, 0.2], velocity=[0.3, 0.4],
                             effort=[0.5, 0.6])
            ref.header.stamp = stamp
            cmd = JointState(name=NAMES, effort=[0.5, 0.6])
            cmd.header.stamp = stamp
            self.ref_pub.publish(ref)
            self.cmd_pub.publish(cmd)


def main(args: Sequence[str] | None = None) -> int:
    """``python -m delay_tools.bench.pingpong --role source|forwarder|responder [--steps N]``.

    ``--executor`` picks the strategy of :mod:`delay_plant.spinning` (default: the process's,
    ``$DELAY_LOOP_EXECUTOR`` or ``events``).
    """
    parser = argparse.ArgumentParser(prog='python -m delay_tools.bench.pingpong')
    parser.add_argument('--role', choices=('source', 'forwarder', 'responder', 'taker'),
                        required=True)
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--with-taker', action='store_true',
                        help='source: also wait for the taker (the recorder floor) to match')
    parser.add_argument('--executor', choices=STRATEGIES, default=None)
    opts, ros_args = parser.parse_known_args(args)
    set_ros_environment_defaults()
    rclpy.init(args=ros_args)
    node: Node | None = None
    try:
        if opts.role == 'taker':
            taker = Taker()
            node = taker
            while rclpy.ok():
                taker.take_all()
                time.sleep(TAKE_PERIOD)
        elif opts.role == 'source':
            source = Source(opts.steps, taker=opts.with_taker)
            node = source
            spin_node_until(source, source.finished.done, strategy=opts.executor)
            print(f'pingpong steps/s {source.steps_per_second:.1f}', flush=True)
        else:
            node = Forwarder() if opts.role == 'forwarder' else Responder()
            spin_node_until(node, lambda: False, strategy=opts.executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
