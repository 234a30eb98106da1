"""The controller node: a control law on the delayed joint states.

Subscribes ``/clock`` and ``/joint_states/delayed``; publishes ``/joint_command`` (name + effort,
stamped with the tick it is for) and ``/reference`` (q_r in position, qd_r in velocity, qdd_r in
effort, same stamp). In ``lockstep`` the n-th delayed message is paired with the n-th /clock tick
(the relay emits exactly one message per tick, in tick order), so the result never depends on the
order in which the two topics are delivered. In ``realtime`` each delayed message is answered at
the latest /clock time.
"""

from __future__ import annotations

import math
import sys
from collections import deque
from typing import Any, Deque, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delay_plant.model_parameters import declare_model_parameters, model_overrides
from delay_plant.models import make_model
from delay_plant.ros_common import (
    check_unique_names,
    diagnostic_array,
    loop_qos,
    ns_from_stamp,
    reorder_to_joints,
    run_node,
    stamp_from_ns,
    steady_clock,
)
from delay_plant.timebase import (
    MAX_STAMP_LEAD_RANGE,
    MAX_STAMP_LEAD_S,
    ns_from_seconds,
    stamp_lead_error,
)

from .errors import ControllerError, GainsError, LawError
from .laws.base import Command, Measurement
from .registry import LAWS, law_defaults, law_names, make_law, parameter_table, params_with_gains

#: The unset value of a law parameter of each type (the law's default then applies).
_UNSET: dict[str, Any] = {'float_list': [float('nan')], 'float': float('nan'), 'str': ''}


#: |q| or |qd| above this (rad, rad/s) is not a measurement but corruption.
MAX_ABS_STATE = 1.0e6


def parse_joint_state(msg: JointState, joint_names: list[str]) -> Measurement:
    """A validated :class:`Measurement` from a JointState (reordered to ``joint_names``).

    Raises:
        LawError: names missing or different, arrays of the wrong length, NaN/inf values.
    """
    n = len(joint_names)
    names = list(msg.name)
    position = list(msg.position)
    velocity = list(msg.velocity)
    if len(position) != n or len(velocity) != n:
        raise LawError(f'position/velocity need {n} entries, got {len(position)} and '
                       f'{len(velocity)}')
    check_unique_names(names, error=LawError)
    position, velocity = reorder_to_joints(names, joint_names, position, velocity, error=LawError)
    if not all(math.isfinite(v) for v in position + velocity):
        raise LawError(f'non-finite state: position {position}, velocity {velocity}')
    if any(abs(v) > MAX_ABS_STATE for v in position + velocity):
        raise LawError(f'absurd state (|value| > {MAX_ABS_STATE:g}): position {position}, '
                       f'velocity {velocity}')
    return Measurement(ns_from_stamp(msg.header.stamp), np.array(position), np.array(velocity))


class ControllerNode(Node):
    """Translates delayed JointState messages into law calls and the law's output into commands."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('controller', **kwargs)
        ro = {'read_only': True}
        self.declare_parameter('controller', 'computed_torque', ParameterDescriptor(
            description='control law: ' + ', '.join(law_names()), **ro))
        self.declare_parameter('model', 'arm2dof', ParameterDescriptor(
            description='the model the law is built on', **ro))
        self.declare_parameter('mode', 'lockstep', ParameterDescriptor(
            description='lockstep (pair the n-th delayed sample with the n-th tick) or realtime',
            **ro))
        law_parameters = parameter_table()
        for name, (kind, description, ranges) in law_parameters.items():
            self.declare_parameter(name, _UNSET[kind], ParameterDescriptor(
                description=description + ' (unset: the law\'s default)',
                additional_constraints=ranges, **ro))
        self.declare_parameter('qos_depth', 1000, ParameterDescriptor(
            description='history depth of the loop topics', **ro))
        self.declare_parameter('gains_file', '', ParameterDescriptor(
            description='gains file (YAML, from the LMI tools) the law takes its gains from; '
                        'refused if its law, model or joints do not match', **ro))
        self.declare_parameter('expected_delay', -1.0, ParameterDescriptor(
            description='the measurement delay of this run, s (checked against the gains '
                        "file's measurement_delay; < 0: not checked)", **ro))
        self.declare_parameter('min_command_subscribers', 1, ParameterDescriptor(
            description='matched /joint_command readers required before the first answer '
                        '(plant or command relay, + recorder)', **ro))
        self.declare_parameter('max_stamp_lead', MAX_STAMP_LEAD_S, ParameterDescriptor(
            description='delayed samples stamped more than this after the latest /clock (0 '
                        'before the first) are refused as forged and counted (stamp_rejected); '
                        'in lockstep they take no tick, s',
            floating_point_range=[FloatingPointRange(
                from_value=MAX_STAMP_LEAD_RANGE[0], to_value=MAX_STAMP_LEAD_RANGE[1],
                step=0.0)], **ro))
        gp = self.get_parameter
        self.mode = str(gp('mode').value)
        if self.mode not in ('lockstep', 'realtime'):
            raise ControllerError(f"parameter mode must be 'lockstep' or 'realtime', "
                                  f"got {self.mode!r}")
        declare_model_parameters(self)  # the law's model: the plant's unless set otherwise
        model_name = str(gp('model').value)
        model = make_model(model_name, model_overrides(self, model_name))
        self.joint_names = list(model.joint_names)
        law_name = str(gp('controller').value)
        accepted = law_defaults(law_name) if law_name in LAWS else {}
        law_params: dict[str, Any] = {}
        for name, (kind, _, _) in law_parameters.items():
            value = gp(name).value
            is_set = (kind == 'float_list' and not all(math.isnan(v) for v in value)) or \
                (kind == 'float' and not math.isnan(value)) or (kind == 'str' and value != '')
            if is_set:
                if name not in accepted:
                    raise ControllerError(f'parameter {name} does not apply to controller '
                                          f'{law_name!r} (it takes {sorted(accepted)})')
                law_params[name] = list(value) if kind == 'float_list' else value
        gains_path = str(gp('gains_file').value)
        self.gains = None
        if gains_path:
            expected = float(gp('expected_delay').value)
            law_params, self.gains = params_with_gains(
                gains_path, law_name, model_name, model.joint_names, law_params,
                expected_delay=expected if expected >= 0 else None)
            self.get_logger().info(f'gains from {gains_path} (sha256 {self.gains.sha256[:12]})')
        if law_name in LAWS and LAWS[law_name].needs_rate and 'rate_hz' not in law_params:
            raise ControllerError(f'controller {law_name!r} needs rate_hz (the sample period '
                                  'its intentional delay h is a multiple of)')
        self.law = make_law(law_name, model, law_params)
        self.ticks: Deque[int] = deque()
        self.samples: Deque[Measurement | None] = deque()
        self.last_valid: Measurement | None = None
        self.latest_clock_ns: int | None = None
        self.answered = 0
        self.rejected = 0
        self.stamp_rejected = 0
        self.max_stamp_lead_ns = ns_from_seconds(float(gp('max_stamp_lead').value))
        self.qos = loop_qos(int(gp('qos_depth').value))
        self.min_command_subscribers = int(gp('min_command_subscribers').value)
        self.clock_sub = self.create_subscription(Clock, '/clock', self._on_clock, self.qos)
        self.state_sub = self.create_subscription(JointState, '/joint_states/delayed',
                                                  self._on_delayed, self.qos)
        self.command_pub: Any = None
        self._command_msg = JointState(name=self.joint_names)
        self._reference_msg = JointState(name=self.joint_names)
        self.reference_pub: Any = None
        self.ready = False
        self.stopped: str | None = None
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', self.qos)
        self.create_timer(1.0, self._publish_status, clock=steady_clock())
        # Publishers appear only once our inputs are matched: the plant waits for the
        # /joint_command publisher, so tick 0 cannot start before this node can hear it.
        self._ready_timer = self.create_timer(0.01, self._create_outputs_when_matched,
                                              clock=steady_clock())

    def _create_outputs_when_matched(self) -> None:
        if self.command_pub is None:
            if self.clock_sub.get_publisher_count() < 1 or \
                    self.state_sub.get_publisher_count() < 1:
                return
            self.reference_pub = self.create_publisher(JointState, '/reference', self.qos)
            self.command_pub = self.create_publisher(JointState, '/joint_command', self.qos)
        # Answer only once the command's readers (plant or command relay, recorder) are matched
        # from our side: they may be volatile, and the first command must reach them.
        if self.command_pub.get_subscription_count() < self.min_command_subscribers:
            return
        self._ready_timer.cancel()
        self.ready = True
        self.get_logger().info(f'{self.law.name} ready ({self.mode})')
        self._drain()

    def _publish_status(self) -> None:
        self.diag_pub.publish(diagnostic_array('controller', 'running' if self.command_pub
                                               else 'waiting for inputs', {
            'answered': self.answered, 'rejected': self.rejected,
            'stamp_rejected': self.stamp_rejected,
            'queued_ticks': len(self.ticks), 'queued_samples': len(self.samples),
            'law': self.law.name}))

    def _on_clock(self, msg: Clock) -> None:
        t_ns = ns_from_stamp(msg.clock)
        self.latest_clock_ns = t_ns
        if self.mode == 'lockstep':
            self.ticks.append(t_ns)
            self._drain()

    def _on_delayed(self, msg: JointState) -> None:
        forged = stamp_lead_error(ns_from_stamp(msg.header.stamp), self.latest_clock_ns or 0,
                                  self.max_stamp_lead_ns, topic='/joint_states/delayed')
        if forged is not None:
            # Not a sample of this run: it takes no tick (lockstep pairing stays intact).
            self.stamp_rejected += 1
            self.rejected += 1
            self.get_logger().warn(f'rejected delayed state: {forged}', throttle_duration_sec=1.0)
            return
        try:
            sample: Measurement | None = parse_joint_state(msg, self.joint_names)
            self.last_valid = sample
        except LawError as exc:
            self.rejected += 1
            self.get_logger().warn(f'rejected delayed state, holding the last valid one: {exc}',
                                   throttle_duration_sec=1.0)
            sample = self.last_valid
        if self.mode == 'lockstep':
            self.samples.append(sample)
            self._drain()
        elif sample is not None and self.latest_clock_ns is not None and self.ready:
            self._answer(self.latest_clock_ns, sample)

    def _drain(self) -> None:
        if not self.ready or self.stopped:
            return
        while self.ticks and self.samples:
            t_ns = self.ticks.popleft()
            sample = self.samples.popleft()
            if sample is None:
                self._stop(f'no valid measurement for tick {t_ns} ns (every delayed sample so '
                           'far was malformed)')
                return
            if sample.stamp_ns > t_ns:
                self._stop(f'lockstep pairing broken: the sample paired with tick {t_ns} ns is '
                           f'stamped {sample.stamp_ns} ns, in the future; is a second relay '
                           'publishing /joint_states/delayed on this ROS_DOMAIN_ID?')
                return
            self._answer(t_ns, sample)

    def _stop(self, reason: str) -> None:
        """Stop answering (the plant then times out and names this node) and say why."""
        self.stopped = reason
        self.get_logger().error(reason)
        self.diag_pub.publish(diagnostic_array('controller', reason, {
            'answered': self.answered}, level=b'\x02'))

    def _answer(self, t_ns: int, sample: Measurement) -> None:
        command: Command = self.law.step(t_ns, sample)
        stamp = stamp_from_ns(t_ns)
        # One message each, refilled per answer (publish serializes at once). The command
        # first: the plant waits for it (lockstep); the reference is only recorded.
        cmd = self._command_msg
        cmd.header.stamp = stamp
        cmd.effort = command.effort.tolist()
        self.command_pub.publish(cmd)
        ref = self._reference_msg
        ref.header.stamp = stamp
        ref.position = command.reference.position.tolist()
        ref.velocity = command.reference.velocity.tolist()
        ref.effort = command.reference.acceleration.tolist()
        self.reference_pub.publish(ref)
        self.answered += 1


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``python -m delay_controller.controller_node --ros-args -p kp:=[16.0,16.0]``."""
    return run_node('controller', ControllerNode, args=args,
                    refuse=(ControllerError, GainsError, ParameterException, ValueError))


if __name__ == '__main__':
    sys.exit(main())
