"""The recorder: raw subscriptions to every loop topic, one rosbag2 MCAP bag per run.

Every message is stored as the CDR bytes that came off the wire; log time = receive time, publish
time = the sender's source timestamp (from the rmw message info). The plant's own topics
(``/clock``, ``/joint_states``) are subscribed last, once the downstream topics are matched, so the
plant (which waits for its subscribers) cannot start tick 0 before the recorder hears everything.
When the plant reports ``finished`` on /diagnostics, the recorder waits until every loop topic has
the reported number of ticks, checks the counts, writes the check into the bag and closes it.
SIGINT/SIGTERM close the bag cleanly too.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from delay_plant.ros_common import diagnostic_array, loop_qos, run_node, steady_clock
from delay_plant.spinning import (
    SPIN_TIMEOUT,
    WaitSetSpinner,
    delivers_message_info,
    make_executor,
)
from delay_tools.bags.cdr import has_header_first, header_stamp_ns, import_message_type
from delay_tools.bags.manifest import base_manifest
from delay_tools.bags.writer import BagWriter, qos_yaml
from delay_tools.errors import BagError, DelayToolsError
from delay_tools.live.server import LiveServer

#: topic -> type of every topic of the loop, in the order they are subscribed (plant's last).
LOOP_TOPICS: dict[str, str] = {
    '/joint_states/delayed': 'sensor_msgs/msg/JointState',
    '/joint_command': 'sensor_msgs/msg/JointState',
    '/reference': 'sensor_msgs/msg/JointState',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/joint_states': 'sensor_msgs/msg/JointState',
}
#: Topics with one message per tick in lockstep.
TICK_TOPICS = ('/clock', '/joint_states', '/joint_states/delayed', '/joint_command', '/reference')
#: Topics subscribed only after the others are matched (the plant waits for these).
GATE_TOPICS = ('/clock', '/joint_states')


class RecorderNode(Node):
    """Writes every loop topic into a bag directory and verifies the counts at the end."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        ro = {'read_only': True}
        self.declare_parameter('output', '', ParameterDescriptor(
            description='bag directory to create (rosbag2 layout, MCAP storage)', **ro))
        self.declare_parameter('overwrite', False, ParameterDescriptor(
            description='replace an existing bag directory', **ro))
        self.declare_parameter('manifest_json', '{}', ParameterDescriptor(
            description='run manifest (JSON object) stored as MCAP metadata', **ro))
        self.declare_parameter('require_publishers', True, ParameterDescriptor(
            description='wait for a matched publisher on every downstream topic before '
                        'subscribing the plant topics', **ro))
        self.declare_parameter('stop_on_plant_done', True, ParameterDescriptor(
            description='close the bag and exit once the plant reports finished and every '
                        'tick topic is complete', **ro))
        self.declare_parameter('drain_timeout', 10.0, ParameterDescriptor(
            description='wall seconds to wait for the last messages after the plant finished',
            **ro))
        self.declare_parameter('qos_depth', 1000, ParameterDescriptor(
            description='history depth of the subscriptions', **ro))
        self.declare_parameter('mode', 'lockstep', ParameterDescriptor(
            description='lockstep: every loop topic has one message per tick; realtime: only '
                        '/clock and /joint_states are checked against the plant\'s count', **ro))
        self.declare_parameter('extra_topics', [''], ParameterDescriptor(
            description='more topics to record, each TOPIC=pkg/msg/Type (not waited for)', **ro))
        self.declare_parameter('flush_period', 1.0, ParameterDescriptor(
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=3600.0, step=0.0)],
            description='wall seconds between chunk flushes: at most this much data is lost if '
                        'the recorder is killed (recover with python -m delay_tools recover)',
            **ro))
        self.declare_parameter('poll_period', 0.005, ParameterDescriptor(
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)],
            description='recorder process: wall seconds between takes of every queued message '
                        '(batched, with the rmw message info, no wake-up per message); 0 = a '
                        'callback per message from the process\'s executor strategy', **ro))
        self.declare_parameter('message_info', True, ParameterDescriptor(
            description='take publish/receive times from the rmw message info (rclpy\'s '
                        'EventsExecutor cannot deliver it: set false there; publish time is then '
                        'the header stamp (ns), or the receive time for types without a header)',
            **ro))
        self.declare_parameter('foxglove_port', -1, ParameterDescriptor(
            description='serve every recorded topic live on a Foxglove WebSocket server at this '
                        'TCP port (-1: off; 0: any free port)', **ro))
        self.declare_parameter('foxglove_host', '127.0.0.1', ParameterDescriptor(
            description='interface the Foxglove server binds to', **ro))
        gp = self.get_parameter
        # The events executor cannot deliver the rmw message info (delay_plant.spinning).
        self.want_message_info = bool(gp('message_info').value)
        self.with_message_info = self.want_message_info and delivers_message_info()
        self._stamped: dict[str, bool] = {}
        output = str(gp('output').value)
        if not output:
            raise BagError('parameter output (the bag directory) is required')
        try:
            extra = json.loads(str(gp('manifest_json').value))
        except json.JSONDecodeError as exc:
            raise BagError(f'parameter manifest_json is not valid JSON: {exc}') from None
        if not isinstance(extra, dict):
            raise BagError('parameter manifest_json must be a JSON object')
        self.qos = loop_qos(int(gp('qos_depth').value))
        depth_yaml = qos_yaml(reliability='reliable', durability='transient_local',
                              history='keep_last', depth=int(gp('qos_depth').value))
        self.subs: dict[str, Any] = {}
        self.received = 0
        self.topics = dict(LOOP_TOPICS)
        self.extra: list[str] = []
        for item in gp('extra_topics').value:
            if not item:
                continue
            topic, sep, msgtype = str(item).partition('=')
            if not sep or not topic.startswith('/'):
                raise BagError(f'parameter extra_topics: expected /topic=pkg/msg/Type, got {item!r}')
            try:
                import_message_type(msgtype)
            except DelayToolsError as exc:
                raise BagError(f'parameter extra_topics: {exc}') from None
            self.topics[topic] = msgtype
            self.extra.append(topic)
        self.tick_topics = TICK_TOPICS + tuple(
            t for t in self.extra if t.startswith('/joint_command') or t == '/joint_states/true')
        if str(gp('mode').value) == 'realtime':
            self.tick_topics = GATE_TOPICS
        self.manifest = {**base_manifest(), **extra, 'recorded_by': 'delay_tools.recorder_node',
                         'ros_domain_id': os.environ.get('ROS_DOMAIN_ID', '0'),
                         'ros_automatic_discovery_range':
                             os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')}
        # The live view binds its port first: a port in use fails before the bag exists.
        self.live: LiveServer | None = None
        if int(gp('foxglove_port').value) >= 0:
            self.live = LiveServer(self.topics, host=str(gp('foxglove_host').value),
                                   port=int(gp('foxglove_port').value),
                                   parameters=self.manifest)
        try:
            self.writer = BagWriter(output, overwrite=bool(gp('overwrite').value))
        except BaseException:
            if self.live is not None:
                self.live.stop()
            raise
        self.writer.add_metadata('delay_loop_manifest', {
            k: v if isinstance(v, str) else json.dumps(v, sort_keys=True)
            for k, v in self.manifest.items()})
        for topic, msgtype in self.topics.items():
            self.writer.add_topic(topic, msgtype, offered_qos_profiles=depth_yaml)
        self.expected_ticks: int | None = None
        self.plant_done_wall: float | None = None
        self.finished: Future = Future()
        self.check: dict[str, Any] = {}
        #: The first failed write (a full disk); nothing more is written after it.
        self.write_error: str | None = None
        for topic in self.topics:
            if topic not in GATE_TOPICS:
                self._subscribe(topic)
        self._gate_timer = self.create_timer(0.01, self._open_gate_when_matched,
                                             clock=steady_clock())
        self._done_timer = self.create_timer(0.05, self._check_done, clock=steady_clock())
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', self.qos)
        self.create_timer(1.0, self._publish_status, clock=steady_clock())
        self.create_timer(float(gp('flush_period').value), self._flush, clock=steady_clock())
        if self.live is not None:
            self.get_logger().info(f'Foxglove live view at {self.live.url} '
                                   f'(foxglove.websocket.v1)')
        self.get_logger().info(f'recording {len(self.topics)} topics into {output}')

    def _subscribe(self, topic: str) -> None:
        msg_class = import_message_type(self.topics[topic])

        def on_message_info(data: bytes, info: Any, topic: str = topic) -> None:
            received = int(info.get('received_timestamp', 0)) or time.time_ns()
            source = int(info.get('source_timestamp', 0)) or received
            self._store(topic, data, received, source)

        stamped = has_header_first(msg_class)
        self._stamped[topic] = stamped

        def on_message(data: bytes, topic: str = topic) -> None:
            received = time.time_ns()
            # No message info: the publish time is the header stamp where there is one.
            source = header_stamp_ns(data) if stamped else received
            self._store(topic, data, received, source)

        callback: Callable[..., None] = on_message_info if self.with_message_info else on_message
        self.subs[topic] = self.create_subscription(msg_class, topic, callback, self.qos,
                                                    raw=True)

    def _write_failed(self, exc: BagError) -> None:
        """A write failed (a full disk): say it once, stop writing, end the recording."""
        if self.write_error is None:
            self.write_error = str(exc)
            self.get_logger().error(str(exc))
        if not self.finished.done():
            self.finished.set_result(False)

    def _flush(self) -> None:
        if self.write_error is not None:
            return
        try:
            self.writer.flush()
        except BagError as exc:
            self._write_failed(exc)

    def take_pending(self) -> int:
        """Take every message queued on the subscriptions (no callbacks) and store it.

        The publish time is the source timestamp of the rmw message info (the receive time if
        the middleware gives none), like the ``message_info`` callbacks; with
        ``message_info:=false`` the header stamp (or the receive time), like the plain ones.

        Returns:
            The number of messages taken.
        """
        taken = 0
        for topic, sub in list(self.subs.items()):
            handle, msg_type = sub.handle, sub.msg_type
            while True:
                item = handle.take_message(msg_type, True)
                if item is None:
                    break
                data, info = item
                if self.want_message_info:
                    received = int(info.get('received_timestamp', 0)) or time.time_ns()
                    source = int(info.get('source_timestamp', 0)) or received
                else:
                    received = time.time_ns()
                    source = header_stamp_ns(data) if self._stamped[topic] else received
                self._store(topic, data, received, source)
                taken += 1
        return taken

    def _store(self, topic: str, data: bytes, received: int, source: int) -> None:
        if self.write_error is not None:
            return
        try:
            self.writer.write(topic, data, received, source)
        except BagError as exc:
            self._write_failed(exc)
            return
        self.received += 1
        if self.live is not None:
            self.live.log(topic, data, received)
        if topic == '/diagnostics':
            self._on_diagnostics(data)

    def _publish_status(self) -> None:
        values: dict[str, Any] = {'messages': self.received, 'topics_subscribed': len(self.subs)}
        if self.live is not None:
            values['live_dropped'] = self.live.dropped_messages
        self.diag_pub.publish(diagnostic_array('recorder', 'recording', values))

    def _open_gate_when_matched(self) -> None:
        if bool(self.get_parameter('require_publishers').value):
            for topic, sub in self.subs.items():
                if topic != '/diagnostics' and topic not in self.extra and \
                        sub.get_publisher_count() < 1:
                    return
        self._gate_timer.cancel()
        for topic in GATE_TOPICS:
            self._subscribe(topic)

    def _on_diagnostics(self, data: bytes) -> None:
        msg = deserialize_message(data, DiagnosticArray)
        for status in msg.status:
            if status.name == 'plant' and status.message == 'finished':
                values = {kv.key: kv.value for kv in status.values}
                try:
                    ticks = int(values.get('ticks_published', '0'))
                except ValueError:  # not the plant's own report: recorded, not believed
                    self.get_logger().warn(
                        f"ignoring a plant 'finished' status with ticks_published="
                        f"{values.get('ticks_published')!r} (not an integer)",
                        throttle_duration_sec=5.0)
                    continue
                self.expected_ticks = ticks
                self.plant_done_wall = time.monotonic()
            elif status.name == 'plant' and status.level == status.ERROR:
                self.expected_ticks = -1
                self.plant_done_wall = time.monotonic()
                self.check['plant_error'] = status.message

    def _check_done(self) -> None:
        if self.plant_done_wall is None or self.finished.done():
            return
        if not bool(self.get_parameter('stop_on_plant_done').value):
            return
        counts = self.writer.message_counts
        complete = self.expected_ticks is not None and self.expected_ticks >= 0 and all(
            counts.get(t, 0) >= self.expected_ticks for t in self.tick_topics)
        timed_out = time.monotonic() - self.plant_done_wall > \
            float(self.get_parameter('drain_timeout').value)
        if complete or timed_out or self.expected_ticks == -1:
            self.finished.set_result(True)

    def verify(self) -> bool:
        """Compare what was written with what the plant published; store the result in the bag."""
        counts = self.writer.message_counts
        self.check.update({'recorded_counts': counts, 'expected_ticks': self.expected_ticks})
        problems = []
        if self.write_error is not None:
            problems.append(f'writing the bag failed: {self.write_error}')
        elif self.expected_ticks is None:
            problems.append('the plant never reported finished (run interrupted)')
        elif self.expected_ticks < 0:
            problems.append(f"the plant stopped with an error: {self.check.get('plant_error')}")
        else:
            for topic in self.tick_topics:
                if counts.get(topic, 0) != self.expected_ticks:
                    problems.append(f'{topic}: {counts.get(topic, 0)} recorded, '
                                    f'{self.expected_ticks} published')
        self.check['ok'] = not problems
        self.check['problems'] = problems
        if self.live is not None:
            self.check['live_view'] = {'connections': self.live.connections,
                                       'dropped_for_slow_clients': self.live.dropped_messages}
        if self.write_error is None:
            try:
                self.writer.add_metadata('delay_loop_check', {
                    k: json.dumps(v, sort_keys=True) for k, v in self.check.items()})
            except BagError as exc:
                self._write_failed(exc)
                problems.append(f'writing the bag failed: {exc}')
                self.check['ok'] = False
        for problem in problems:
            if self.write_error is not None:
                break  # already said once, in full
            self.get_logger().error(f'count check: {problem}')
        if not problems:
            self.get_logger().info(f'count check ok: {self.expected_ticks} ticks on every loop '
                                   f'topic, {sum(counts.values())} messages')
        return not problems

    def close(self, *, commit: bool = True) -> bool:
        """Close the bag; replace an old one (``overwrite``) only if ``commit``. False: failed."""
        try:
            return self._close_bag(commit)
        finally:
            if self.live is not None:
                self.live.stop(flush=1.0)
                self.get_logger().info(f'Foxglove live view closed ({self.live.dropped_messages} '
                                       'messages dropped for slow clients)')

    def _close_bag(self, commit: bool) -> bool:
        try:
            self.writer.close(commit=commit)
        except BagError as exc:
            if self.write_error is None:
                self.get_logger().error(str(exc))
            else:
                self.get_logger().error(
                    f'the bag could not be closed either; recover what reached the disk with '
                    f'`python -m delay_tools recover {self.writer.location} --out <new bag>`')
            return False
        if self.writer.location != self.writer.path:
            self.get_logger().warn(
                f'run failed: the old bag {self.writer.path} is kept; this run\'s bag is '
                f'{self.writer.location}')
        return True


def drain(executor: Any, node: RecorderNode, *, quiet: float = 0.3,
          limit: float = 10.0, poll: bool = False) -> None:
    """Keep taking messages until none arrived for ``quiet`` seconds (at most ``limit``).

    ``poll``: the executor runs timers only and :meth:`RecorderNode.take_pending` takes.
    """
    start = last_change = time.monotonic()
    last = node.received
    while time.monotonic() - last_change < quiet and time.monotonic() - start < limit:
        executor.spin_once(timeout_sec=0.05)
        if poll:
            node.take_pending()
        if node.received != last:
            last = node.received
            last_change = time.monotonic()


class BatchTake:
    """The recorder's batch step: its timers (a timers-only wait set), then every queued message.

    Called every :attr:`period` (``poll_period``) s by the recorder's own process (:func:`main`)
    or, in a process that spins other nodes, between their callbacks; the recorder node is then
    in no executor, so no message is dispatched to it one by one.

    Raises:
        DelayToolsError: the recorder's ``poll_period`` is 0 (one callback per message).
    """

    def __init__(self, node: RecorderNode) -> None:
        self.node = node
        self.period = float(node.get_parameter('poll_period').value)
        if not self.period > 0:
            raise DelayToolsError('batch take: the recorder has poll_period 0 (it takes one '
                                  'message per callback)')
        self.timers = WaitSetSpinner(context=node.context, subscriptions=False)
        self.timers.add_node(node)

    def __call__(self) -> int:
        """Run the due timers, take and store every queued message; the number taken."""
        self.timers.spin_once(timeout_sec=0.0)
        return self.node.take_pending()

    def shutdown(self) -> None:
        """Forget the node."""
        self.timers.shutdown()


def spin_taking(executor: Any, done: Callable[[], bool], timeout: float,
                batch: BatchTake | None = None) -> None:
    """Spin ``executor`` until ``done()``; ``batch``: also the recorder's batch take, every its
    period between the callbacks (the recorder in the same process, in no executor).

    Raises:
        TimeoutError: not done within ``timeout`` s of wall time.
    """
    end = time.monotonic() + timeout
    next_take = time.monotonic()
    wait = min(SPIN_TIMEOUT, batch.period) if batch is not None else SPIN_TIMEOUT
    while not done():
        now = time.monotonic()
        if now > end:
            raise TimeoutError(f'the run did not finish within {timeout:g} s')
        if batch is not None and now >= next_take:
            batch()
            next_take = now + batch.period
        executor.spin_once(timeout_sec=wait)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``python -m delay_tools.recorder_node --ros-args -p output:=runs/x``.

    SIGINT and SIGTERM do not tear the context down at once: the recorder first takes every
    message already delivered to its subscriptions, then checks the counts and closes the bag.
    """
    stop = threading.Event()
    executors: list[Any] = []

    def build() -> RecorderNode:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
        return RecorderNode()

    def run(node: RecorderNode) -> int:
        poll = float(node.get_parameter('poll_period').value) > 0
        # Polling: timers from a timers-only wait set, messages taken in batches every
        # poll_period (no wake-up per message, message info kept); else one callback per
        # message.
        batch = BatchTake(node) if poll else None
        executor = batch.timers if batch is not None else make_executor(context=node.context)
        executors.append(executor)
        if batch is None:
            executor.add_node(node)
        while not node.finished.done() and not stop.is_set():
            if batch is not None:
                batch()
                time.sleep(batch.period)
            else:
                executor.spin_once(timeout_sec=0.05)
        drain(executor, node, limit=float(node.get_parameter('drain_timeout').value),
              poll=poll)
        return 0

    def finish(node: RecorderNode) -> int:
        ok = False
        try:
            ok = node.verify()
        finally:
            closed = node.close(commit=ok)
            for executor in executors:
                executor.shutdown()
        return 0 if ok and closed else 1

    return run_node('recorder', build, run, args=args,
                    refuse=(DelayToolsError, ParameterException, ValueError), finish=finish,
                    init_kwargs={'signal_handler_options': SignalHandlerOptions.NO})


if __name__ == '__main__':
    sys.exit(main())
