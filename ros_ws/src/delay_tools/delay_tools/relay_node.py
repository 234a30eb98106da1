"""The delay relay: republishes each stamped message unchanged, d seconds after its stamp.

Generic over the message type (raw CDR in, the same bytes out); the delay is measured from the
message's ``header.stamp`` (acquisition time), never from its arrival. In ``lockstep`` each input
is a tick: the relay emits exactly one message per input, the newest one due (stamp + d <= tick),
or the first message received while none is due yet (the initial history).
In ``realtime`` the first message is emitted at once (initial history) and every message once
more, in stamp order, at the first /clock time >= stamp + d.
"""

from __future__ import annotations

import sys
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from delay_plant.ros_common import diagnostic_array, loop_qos, ns_from_stamp, run_node, steady_clock
from delay_plant.timebase import (
    MAX_STAMP_LEAD_RANGE,
    MAX_STAMP_LEAD_S,
    ns_from_seconds,
    stamp_lead_error,
)
from delay_tools.bags.cdr import has_header_first, header_stamp_ns, import_message_type
from delay_tools.errors import RelayError
from delay_tools.loop.channel import CHANNEL_PARAMETERS, Channel, ChannelParameter, channel_model_from_ros
from delay_tools.loop.delay_line import DelayLine


def channel_descriptor(parameter: ChannelParameter) -> ParameterDescriptor:
    """The read-only ROS descriptor of one channel parameter (description and range)."""
    descriptor = ParameterDescriptor(description=parameter.ros_description, read_only=True)
    if parameter.range is not None:
        low, high = parameter.range
        if parameter.type is int:
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                     step=1)]
        else:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return descriptor


class RelayNode(Node):
    """Holds every message of ``input_topic`` for ``delay`` seconds, then publishes it."""

    def __init__(self, node_name: str = 'relay', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter('input_topic', '/joint_states', ParameterDescriptor(
            description='topic to delay', read_only=True))
        self.declare_parameter('output_topic', '/joint_states/delayed', ParameterDescriptor(
            description='topic the delayed messages are published on', read_only=True))
        self.declare_parameter('message_type', 'sensor_msgs/msg/JointState', ParameterDescriptor(
            description='message type (pkg/msg/Type) with a std_msgs/Header first', read_only=True))
        self.declare_parameter('mode', 'lockstep', ParameterDescriptor(
            description='lockstep (one output per input) or realtime (release on /clock)',
            read_only=True))
        self.declare_parameter('qos_depth', 1000, ParameterDescriptor(
            description='history depth of both topics', read_only=True))
        self.declare_parameter('max_stamp_lead', MAX_STAMP_LEAD_S, ParameterDescriptor(
            description="inputs stamped more than this after the relay's clock (realtime: the "
                        'latest /clock; lockstep: the previous accepted stamp, 0 before the '
                        'first) are refused as forged and counted (stamp_rejected), s',
            read_only=True, floating_point_range=[FloatingPointRange(
                from_value=MAX_STAMP_LEAD_RANGE[0], to_value=MAX_STAMP_LEAD_RANGE[1],
                step=0.0)]))
        for parameter in CHANNEL_PARAMETERS:
            self.declare_parameter(parameter.name, parameter.default, channel_descriptor(parameter))
        gp = self.get_parameter
        self.mode = str(gp('mode').value)
        if self.mode not in ('lockstep', 'realtime'):
            raise RelayError(f"parameter mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        delay = float(gp('delay').value)
        if not delay >= 0:
            raise RelayError(f'parameter delay must be >= 0 s, got {delay!r}')
        msg_type_name = str(gp('message_type').value)
        msg_class = import_message_type(msg_type_name)
        if not has_header_first(msg_class):
            raise RelayError(f'parameter message_type: {msg_type_name} has no std_msgs/Header '
                             'as its first field, so it carries no stamp to delay from')
        self.model = channel_model_from_ros(
            {p.name: gp(p.name).value for p in CHANNEL_PARAMETERS})
        self.channel = Channel(self.model)
        self.line: DelayLine[bytes] = DelayLine(ns_from_seconds(delay), order=self.model.order)
        self.relayed = 0
        self.history_sent = False
        self.rejected = 0
        self.stamp_rejected = 0
        self.max_stamp_lead_ns = ns_from_seconds(float(gp('max_stamp_lead').value))
        self.latest_clock_ns = 0
        qos = loop_qos(int(gp('qos_depth').value))
        self.publisher = self.create_publisher(msg_class, str(gp('output_topic').value), qos)
        # Volatile input: the plant waits for this subscription to match before tick 0, and a
        # restarted relay must not replay the plant's history as fresh samples.
        self.subscription = self.create_subscription(
            msg_class, str(gp('input_topic').value), self._on_input,
            loop_qos(int(gp('qos_depth').value), history=False), raw=True)
        if self.mode == 'realtime':
            self.clock_sub = self.create_subscription(Clock, '/clock', self._on_clock, qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos)
        self.create_timer(1.0, self._publish_status, clock=steady_clock())
        self.get_logger().info(
            f'{self.mode} relay {gp("input_topic").value} -> {gp("output_topic").value}, '
            f'd = {delay:g} s, channel {self.model.kind}, dropout {self.model.dropout}, '
            f'order {self.model.order}, seed {self.model.seed}')

    def _publish_status(self) -> None:
        self.diag_pub.publish(diagnostic_array(self.get_name(), 'running', {
            'relayed': self.relayed, 'rejected': self.rejected,
            'stamp_rejected': self.stamp_rejected, 'pending': self.line.pending,
            'dropped': self.channel.dropped, 'superseded': self.line.superseded,
            'delay_ns': self.line.delay_ns, 'channel': self.model.kind, 'seed': self.model.seed}))

    def _on_input(self, data: bytes) -> None:
        try:
            stamp_ns = header_stamp_ns(data)
            if self.mode == 'realtime':
                now_ns = self.latest_clock_ns
            else:  # lockstep: each input is a tick; the clock is the previous tick's stamp
                now_ns = self.line.last_stamp or 0
            forged = stamp_lead_error(stamp_ns, now_ns, self.max_stamp_lead_ns,
                                      topic='input sample')
            if forged is not None:
                # Refused before the channel draws and before the line sees it: a forged stamp
                # never becomes "the previous sample" that every later one must follow.
                self.stamp_rejected += 1
                raise RelayError(forged)
            if not self.line.accepts(stamp_ns):  # before drawing: keep the draws in step
                raise RelayError(f'sample stamp {stamp_ns} ns is not after the previous one')
            delay_ns = self.channel.draw()
            if delay_ns is None:
                self.line.note_dropped(stamp_ns, data)
            else:
                self.line.push(stamp_ns, data, delay_ns)
            if self.mode == 'lockstep':
                _, out = self.line.release(stamp_ns)
                self.publisher.publish(out)
                self.relayed += 1
            elif not self.history_sent:
                self.history_sent = True
                # Realtime initial history: the first sample goes out at once (so the controller
                # can start), and again when it is due.
                self.publisher.publish(data)
                self.relayed += 1
        except RelayError as exc:
            self.rejected += 1
            self.get_logger().warn(f'dropped input message: {exc}', throttle_duration_sec=1.0)

    def _on_clock(self, msg: Clock) -> None:
        now_ns = ns_from_stamp(msg.clock)
        self.latest_clock_ns = max(self.latest_clock_ns, now_ns)
        for _, out in self.line.pop_due(now_ns):
            self.publisher.publish(out)
            self.relayed += 1


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``python -m delay_tools.relay_node --ros-args -p delay:=0.1``."""
    return run_node('relay', RelayNode, args=args,
                    refuse=(RelayError, ParameterException, ValueError))


if __name__ == '__main__':
    sys.exit(main())
