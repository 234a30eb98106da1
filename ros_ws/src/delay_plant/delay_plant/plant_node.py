"""The plant node: integrates the robot model and is the loop's only clock.

Publishes ``/clock`` (rosgraph_msgs/Clock) and ``/joint_states`` (sensor_msgs/JointState: q, qd and
the effort applied over the previous period; header.stamp = acquisition time), applies
``/joint_command`` (sensor_msgs/JointState, name + effort; header.stamp = the tick it is for).

Modes: ``lockstep`` (default) publishes tick k and waits for the command stamped t_k before it
integrates to t_{k+1}; a command for another tick, or none within ``command_timeout`` seconds of
wall time, stops the run with an error naming the silent node. ``realtime`` steps on a wall-clock
timer and applies the latest valid command (zero-order hold).

The protocol itself (ticks, deadline, watchdog, which node is silent) is
:class:`delay_plant.protocol.PlantProtocol`; this module translates messages, parameters and timers
into its calls.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from typing import Any, Sequence

if __name__ == '__main__':
    # Stopped while still importing (the launcher's Ctrl-C during start-up): exit quietly with
    # 130 instead of a KeyboardInterrupt traceback; run_node puts the usual handler back.
    def _exit_quietly(*_: object) -> None:
        raise SystemExit(130)

    _exit_quietly.startup_guard = True  # type: ignore[attr-defined]
    signal.signal(signal.SIGINT, _exit_quietly)

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .errors import CommandError, PlantError
from .limits import PLANT_LIMITS
from .model_parameters import declare_model_parameters, model_overrides
from .models import make_model
from .plant import PlantStepper
from .protocol import PlantProtocol, check_mode
from .ros_common import (
    check_unique_names,
    diagnostic_array,
    loop_qos,
    ns_from_stamp,
    reorder_to_joints,
    run_node,
    stamp_from_ns,
    steady_clock,
)
from .scheduling import CpuLatencyRequest, grant_text, request_realtime
from .sensor import NoiseModel, NoiseSource
from .spinning import capped_busy_wait, spin_node_until, spin_paced
from .timebase import (
    MAX_STAMP_LEAD_RANGE,
    MAX_STAMP_LEAD_S,
    ns_from_seconds,
    rate_from_period_ns,
    seconds_from_ns,
)


def _descriptor(description: str, *, read_only: bool = True, float_range: tuple | None = None,
                int_range: tuple | None = None) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range is not None:
        desc.integer_range = [IntegerRange(from_value=int(int_range[0]),
                                           to_value=int(int_range[1]), step=1)]
    return desc


#: Realtime: most periods one late timer callback steps to catch up with wall time.
MAX_CATCH_UP = 50


class PlantNode(Node):
    """Integrates the model, publishes the clock and the joint states, applies commands."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('plant', **kwargs)
        p = self.declare_parameter
        p('model', 'arm2dof', _descriptor('plant model: arm2dof'))
        p('mode', 'lockstep', _descriptor('lockstep (wait for each command) or realtime'))
        p('rate_hz', 1000.0, _descriptor('control and measurement rate, Hz',
                                          float_range=PLANT_LIMITS['rate_hz']))
        p('substeps', 1, _descriptor('RK4 sub-steps per control period',
                                     int_range=PLANT_LIMITS['substeps']))
        p('duration', 10.0, _descriptor('simulated time to run, s (the plant then stops)',
                                         float_range=PLANT_LIMITS['duration']))
        p('initial_position', [0.0, 0.0], _descriptor('q(0), rad'))
        p('initial_velocity', [0.0, 0.0], _descriptor('qd(0), rad/s'))
        p('effort_limit', [50.0, 50.0], _descriptor(
            'symmetric effort limit per joint (N m for arm2dof, V for motor_joints)'))
        p('command_timeout', 10.0, _descriptor(
            'lockstep: wall-clock seconds to wait for a tick\'s command before failing',
            float_range=(0.01, 3600.0)))
        p('startup_timeout', 60.0, _descriptor(
            'wall-clock seconds to wait for every endpoint to match before tick 0',
            float_range=(0.1, 3600.0)))
        p('min_state_subscribers', 1, _descriptor(
            'matched /joint_states subscriptions required before tick 0 (relay + recorder = 2)',
            int_range=(0, 100)))
        p('min_clock_subscribers', 1, _descriptor(
            'matched /clock subscriptions required before tick 0', int_range=(0, 100)))
        p('qos_depth', 1000, _descriptor('history depth of the loop topics', int_range=(1, 100000)))
        p('max_abs_command', 1.0e6, _descriptor(
            'commands with any |effort| above this are rejected as absurd (N m); below it they '
            'are saturated to effort_limit', float_range=(0.0, 1.0e300)))
        p('max_command_age', 1.0, _descriptor(
            'realtime: commands stamped more than this before now are rejected, s',
            float_range=(0.0, 1.0e6)))
        p('max_stamp_lead', MAX_STAMP_LEAD_S, _descriptor(
            'commands stamped more than this after the current tick are refused as forged and '
            'counted (stamps_rejected), never taken as a tick\'s answer, s',
            float_range=MAX_STAMP_LEAD_RANGE))
        p('watchdog_periods', 50, _descriptor(
            'realtime: periods without a valid command before the safe effort is applied',
            int_range=(1, 1000000)))
        p('safe_effort', 'zero', _descriptor(
            'realtime watchdog effort: zero or gravity (gravity compensation of the model)'))
        p('command_topic', '/joint_command', _descriptor(
            'topic of the JointState commands (/joint_command/delayed behind a command relay)'))
        p('command_pairing', 'stamp', _descriptor(
            "lockstep: 'stamp' = the command must carry the tick's stamp; 'sequence' = the n-th "
            "command is the n-th tick's (behind a command-path delay relay; stamp <= tick)"))
        p('command_source', 'joint_command', _descriptor(
            'lockstep: which input answers a tick: joint_command (JointState, stamped) or '
            'effort_controller (/effort_controller/commands, Float64MultiArray, unstamped)'))
        p('effort_joint_order', [''], _descriptor(
            'joint order of /effort_controller/commands (std_msgs/Float64MultiArray); '
            'empty = the model\'s joint order'))
        p('realtime_priority', 50, _descriptor(
            'realtime: SCHED_FIFO priority (1-99) of the thread that paces the steps when the '
            'plant runs as its own process; 0 = normal scheduling. Not permitted (no '
            'CAP_SYS_NICE): a warning, and the run goes on normally scheduled',
            int_range=(0, 99)))
        p('cpu_dma_latency', 0, _descriptor(
            'realtime: while the run lasts, ask the kernel (PM QoS, /dev/cpu_dma_latency) to keep '
            'CPU wake-up latency at most this, microseconds (0 = the CPUs poll instead of '
            'halting); -1 = no request. Not permitted: a warning, and the run goes on',
            int_range=(-1, 1000000)))
        p('pacing_busy_wait', 0.00015, _descriptor(
            'realtime, own process: the last part of each period the plant waits for by polling '
            'the clock (still taking commands) instead of sleeping, s, at most a quarter of the '
            'period (a longer value is cut to it); 0 = sleep to the deadline',
            float_range=(0.0, 0.01)))
        declare_model_parameters(self)
        p('noise', 'none', _descriptor('position measurement noise: none, chirp or white'))
        p('noise_amplitude', 0.03, _descriptor('chirp amplitude / white standard deviation, rad',
                                               float_range=PLANT_LIMITS['noise_amplitude']))
        p('noise_velocity_amplitude', 0.0, _descriptor(
            'white noise standard deviation on the published velocities, rad/s (0: exact)',
            float_range=PLANT_LIMITS['noise_velocity_amplitude']))
        p('noise_f0', 1.0, _descriptor('chirp start frequency, Hz',
                                        float_range=PLANT_LIMITS['noise_f0']))
        p('noise_f1', 100.0, _descriptor('chirp end frequency, Hz',
                                          float_range=PLANT_LIMITS['noise_f1']))
        p('noise_windows', [-1.0, -1.0], _descriptor(
            'noise time windows [start0, end0, start1, end1, ...] s; [-1.0, -1.0] = whole run'))
        p('noise_seed', 0, _descriptor('seed of the white noise generator',
                                       int_range=PLANT_LIMITS['noise_seed']))

        gp = self.get_parameter
        model_name = str(gp('model').value)
        overrides = model_overrides(self, model_name)
        self.mode = str(gp('mode').value)
        check_mode(self.mode)
        self.model = make_model(model_name, overrides)
        self.stepper = PlantStepper.create(
            self.model, rate_hz=float(gp('rate_hz').value), substeps=int(gp('substeps').value),
            effort_limit=list(gp('effort_limit').value))
        n = self.stepper.n_joints
        q0 = np.asarray(gp('initial_position').value, dtype=np.float64)
        qd0 = np.asarray(gp('initial_velocity').value, dtype=np.float64)
        if q0.shape != (n,) or qd0.shape != (n,):
            raise PlantError(f'parameters initial_position/initial_velocity need {n} entries, '
                             f'got {q0.shape[0]} and {qd0.shape[0]}')
        self.joint_names = list(self.model.joint_names)
        self.noise = NoiseSource(NoiseModel.from_flat_windows(
            flat=list(gp('noise_windows').value), kind=str(gp('noise').value),
            amplitude=float(gp('noise_amplitude').value), f0=float(gp('noise_f0').value),
            f1=float(gp('noise_f1').value), seed=int(gp('noise_seed').value),
            velocity_amplitude=float(gp('noise_velocity_amplitude').value)), n)
        self.state = np.concatenate((q0, qd0))
        self._state_msg = JointState(name=self.joint_names)
        self._clock_msg = Clock()
        self.applied = np.zeros(n)
        self.last_ticks = int(round(float(gp('duration').value) * float(gp('rate_hz').value)))
        self.startup_timeout = float(gp('startup_timeout').value)
        self.started_wall = 0.0
        self.wall_seconds = 0.0
        self.finished: Future = Future()
        self.error: str | None = None

        qos = loop_qos(int(gp('qos_depth').value))
        self.clock_pub = self.create_publisher(Clock, '/clock', qos)
        self.state_pub = self.create_publisher(JointState, '/joint_states', qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos)
        # With a noisy sensor the exact state is published too, for analysis only.
        self.truth_pub = self.create_publisher(JointState, '/joint_states/true', qos) \
            if self.noise.model.kind != 'none' else None
        self.command_topic = str(gp('command_topic').value)
        self.protocol = PlantProtocol(
            mode=self.mode, period_ns=self.stepper.period_ns, last_ticks=self.last_ticks,
            command_timeout=float(gp('command_timeout').value),
            command_pairing=str(gp('command_pairing').value),
            command_topic=self.command_topic,
            watchdog_periods=int(gp('watchdog_periods').value),
            max_command_age_ns=ns_from_seconds(float(gp('max_command_age').value)),
            max_stamp_lead_ns=ns_from_seconds(float(gp('max_stamp_lead').value)))
        self.command_source = str(gp('command_source').value)
        if self.command_source not in ('joint_command', 'effort_controller'):
            raise PlantError(f"parameter command_source must be 'joint_command' or "
                             f"'effort_controller', got {self.command_source!r}")
        # Volatile: a restarted plant must not take a previous run's stored commands; the
        # controller publishes only once this subscription is matched (min_command_subscribers).
        self.command_sub = self.create_subscription(JointState, self.command_topic,
                                                    self._on_command, loop_qos(
                                                        int(gp('qos_depth').value), history=False))
        # Who answered what: the other nodes' /diagnostics (1 Hz) carry their counters, which
        # name the silent node after a timeout without a per-tick subscription here.
        self.diag_sub = self.create_subscription(DiagnosticArray, '/diagnostics',
                                                 self._on_diagnostics, qos)
        order = [str(j) for j in gp('effort_joint_order').value if str(j)] or self.joint_names
        if sorted(order) != sorted(self.joint_names):
            raise PlantError(f'parameter effort_joint_order {order} must list the joints '
                             f'{self.joint_names}')
        self.effort_joint_order = order
        self.safe_effort = str(gp('safe_effort').value)
        if self.safe_effort not in ('zero', 'gravity'):
            raise PlantError(f"parameter safe_effort must be 'zero' or 'gravity', "
                             f"got {self.safe_effort!r}")
        if self.safe_effort == 'gravity' and not hasattr(self.model, 'gravity'):
            raise PlantError(f'safe_effort gravity: model {self.model.name} has no gravity term')
        self.max_abs_command = float(gp('max_abs_command').value)
        # Only subscribed when it can be used: every entity costs the executor on each tick.
        self.effort_sub = self.create_subscription(
            Float64MultiArray, '/effort_controller/commands', self._on_effort_array, qos) \
            if self.mode == 'realtime' or self.command_source == 'effort_controller' else None
        self.status_timer = self.create_timer(1.0, self._publish_status, clock=steady_clock())
        self._startup_began = time.monotonic()
        self._wait_timer = self.create_timer(0.01, self._wait_for_graph, clock=steady_clock())
        self._watchdog: Any = None
        self._rt_base: float | None = None
        #: Realtime: the steps are paced by the caller's loop (:func:`_run`: the plant's own
        #: process) through :meth:`realtime_next_due`, not by a wall-clock timer.
        self.paced = False
        self.realtime_priority = int(gp('realtime_priority').value)
        self.cpu_dma_latency = int(gp('cpu_dma_latency').value)
        self.period_s = seconds_from_ns(self.stepper.period_ns)
        #: The busy wait used: ``pacing_busy_wait`` cut to a quarter of the period.
        self.busy_wait_s = capped_busy_wait(float(gp('pacing_busy_wait').value), self.period_s)
        #: Realtime: what the operating system granted (:mod:`delay_plant.scheduling`).
        self.os_grants: dict[str, str] = {}

    # -- the protocol's counters, as the node's attributes ---------------------------------------
    @property
    def tick(self) -> int:
        """The current tick k (t_k = k * period)."""
        return self.protocol.tick

    @property
    def published(self) -> int:
        """Ticks published."""
        return self.protocol.published

    @property
    def rejected(self) -> int:
        """Commands rejected."""
        return self.protocol.rejected

    @property
    def watchdog_episodes(self) -> int:
        """Realtime: times the watchdog took over."""
        return self.protocol.watchdog_episodes

    @property
    def watchdog_ticks(self) -> int:
        """Realtime: periods the safe effort was applied."""
        return self.protocol.watchdog_ticks

    # -- start-up -------------------------------------------------------------------------------
    def _graph_ready(self) -> tuple[bool, str]:
        gp = self.get_parameter
        need_state = int(gp('min_state_subscribers').value)
        need_clock = int(gp('min_clock_subscribers').value)
        have_state = self.state_pub.get_subscription_count()
        have_clock = self.clock_pub.get_subscription_count()
        have_cmd = self.command_sub.get_publisher_count()
        missing = []
        if have_state < need_state:
            missing.append(f'/joint_states subscribers {have_state}/{need_state}')
        if have_clock < need_clock:
            missing.append(f'/clock subscribers {have_clock}/{need_clock}')
        if self.mode == 'lockstep' and self.command_source == 'effort_controller':
            if self.effort_sub is not None and self.effort_sub.get_publisher_count() < 1:
                missing.append('/effort_controller/commands publishers 0/1')
        elif self.mode == 'lockstep' and have_cmd < 1:
            missing.append(f'{self.command_topic} publishers 0/1 (controller)')
        return not missing, ', '.join(missing)

    def _wait_for_graph(self) -> None:
        ready, missing = self._graph_ready()
        if not ready:
            if time.monotonic() - self._startup_began > self.startup_timeout:
                self._fail(f'startup: not every endpoint matched within {self.startup_timeout} s: '
                           f'{missing}')
            return
        self._wait_timer.cancel()
        self.get_logger().info(
            f'graph matched after {time.monotonic() - self._startup_began:.2f} s; '
            f'{self.mode} run of {self.last_ticks} periods at '
            f'{rate_from_period_ns(self.stepper.period_ns):g} Hz')
        self.started_wall = time.monotonic()
        if self.mode == 'lockstep':
            self._watchdog = self.create_timer(0.05, self._check_deadline, clock=steady_clock())
            self._publish_tick()
        elif self.paced:
            self._rt_base = time.monotonic()  # tick 0 is due now; _run's loop steps it
        else:
            self._watchdog = self.create_timer(self.period_s, self._realtime_step,
                                              clock=steady_clock())

    def realtime_next_due(self) -> float | None:
        """Realtime, paced: the monotonic wall time (s) the next period's step is due; None
        before the run started."""
        if self._rt_base is None:
            return None
        return self._rt_base + self.tick * self.period_s

    # -- publishing ----------------------------------------------------------------------------
    def _t_ns(self) -> int:
        """Simulation time of the current tick, ns."""
        return self.protocol.t_ns

    def _publish_tick(self) -> None:
        t_ns = self.protocol.t_ns
        stamp = stamp_from_ns(t_ns)
        n = self.stepper.n_joints
        msg = self._state_msg  # one message, refilled per tick (publish serializes at once)
        msg.header.stamp = stamp
        msg.velocity = self.state[n:].tolist()
        msg.effort = self.applied.tolist()
        if self.truth_pub is not None:
            msg.position = self.state[:n].tolist()
            self.truth_pub.publish(msg)  # ground truth first, then the sensor's reading
            position_noise, velocity_noise = self.noise.sample_state(seconds_from_ns(t_ns))
            msg.position = (self.state[:n] + position_noise).tolist()
            if velocity_noise is not None:
                msg.velocity = (self.state[n:] + velocity_noise).tolist()
        else:
            msg.position = self.state[:n].tolist()
        self.state_pub.publish(msg)
        # the clock after the state: the relay, first on the tick's path, starts sooner
        self._clock_msg.clock = stamp
        self.clock_pub.publish(self._clock_msg)
        self.protocol.tick_published(time.monotonic())

    # -- commands ------------------------------------------------------------------------------
    def _parse_command(self, msg: JointState) -> tuple[int, list[float]]:
        n = self.stepper.n_joints
        names = list(msg.name)
        effort = list(msg.effort)
        if not names:
            raise CommandError('/joint_command has no joint names')
        check_unique_names(names, topic='/joint_command', error=CommandError)
        if len(effort) != n:
            raise CommandError(f'/joint_command effort has {len(effort)} entries, expected {n}')
        effort, = reorder_to_joints(names, self.joint_names, effort, topic='/joint_command',
                                    error=CommandError)
        if not all(math.isfinite(v) for v in effort):
            raise CommandError(f'/joint_command effort is not finite: {effort}')
        if any(abs(v) > self.max_abs_command for v in effort):
            raise CommandError(f'/joint_command effort {effort} exceeds max_abs_command '
                               f'{self.max_abs_command:g} (absurd, not saturated)')
        stamp_ns = ns_from_stamp(msg.header.stamp)
        self.protocol.check_stamp_lead(stamp_ns)
        if self.mode == 'realtime':
            self.protocol.check_command_stamp(stamp_ns)
        return stamp_ns, effort

    def _on_effort_array(self, msg: Float64MultiArray) -> None:
        """ros2_control-style input: efforts in ``effort_joint_order``; no stamp, so in lockstep
        (with ``command_source:=effort_controller``) it is the command of the awaited tick."""
        if self.mode == 'lockstep' and self.command_source != 'effort_controller':
            self.protocol.rejected += 1
            self.get_logger().warn('rejected /effort_controller/commands: in lockstep the plant '
                                   'takes /joint_command (set command_source:=effort_controller)',
                                   throttle_duration_sec=1.0)
            return
        data = list(msg.data)
        order = self.effort_joint_order
        try:
            if len(data) != len(order):
                raise CommandError(f'/effort_controller/commands has {len(data)} entries, '
                                   f'expected {len(order)} ({order})')
            effort, = reorder_to_joints(order, self.joint_names, data, error=CommandError)
            if not all(math.isfinite(v) for v in effort):
                raise CommandError(f'/effort_controller/commands is not finite: {data}')
            if any(abs(v) > self.max_abs_command for v in effort):
                raise CommandError(f'/effort_controller/commands {data} exceeds max_abs_command '
                                   f'{self.max_abs_command:g}')
        except CommandError as exc:
            self.protocol.refused(str(exc))
            self.get_logger().warn(f'rejected command: {exc}', throttle_duration_sec=1.0)
            return
        self._apply_command(self.protocol.t_ns, effort)

    def _on_command(self, msg: JointState) -> None:
        if self.mode == 'lockstep' and self.command_source != 'joint_command':
            self.protocol.rejected += 1
            self.get_logger().warn(f'rejected {self.command_topic}: command_source is '
                                   f'{self.command_source}', throttle_duration_sec=1.0)
            return
        try:
            stamp_ns, effort = self._parse_command(msg)
        except CommandError as exc:
            self.protocol.refused(str(exc))
            self.get_logger().warn(f'rejected command: {exc}', throttle_duration_sec=1.0)
            return
        self._apply_command(stamp_ns, effort)

    def _apply_command(self, stamp_ns: int, effort: list[float]) -> None:
        if self.mode == 'realtime':
            self.applied = self.stepper.saturate(effort)
            back = self.protocol.command_received()
            if back is not None:
                self.get_logger().info(back)
            return
        try:
            more = self.protocol.accept(stamp_ns)
        except CommandError as exc:  # for another tick: refused and counted, the run goes on
            self.protocol.refused(str(exc))
            self.get_logger().warn(f'rejected command: {exc}', throttle_duration_sec=1.0)
            return
        if not more:
            self._finish()
            return
        self.applied = self.stepper.saturate(effort)
        self.state = self.stepper.step(self.protocol.t_ns, self.state, self.applied)
        self.protocol.advance()
        self._publish_tick()

    def _realtime_step(self) -> None:
        """Timer callback: step every period due by now (the first call is tick 0).

        A late timer (rcl skips the periods it missed) is caught up here, at most
        :data:`MAX_CATCH_UP` periods per call, so simulated time keeps pace with wall time.
        """
        now = time.monotonic()
        if self._rt_base is None:
            self._rt_base = now
        if self.finished.done():
            return
        due = int((now - self._rt_base) * 1e9) // self.stepper.period_ns
        for i in range(max(1, min(due - self.tick + 1, MAX_CATCH_UP))):
            if self.finished.done() or not self._realtime_period(catch_up=i > 0):
                return

    def _realtime_period(self, *, catch_up: bool = False) -> bool:
        """One realtime period; False once the run is finished."""
        safe, took_over = self.protocol.period_started(time.monotonic(), self.safe_effort,
                                                       catch_up=catch_up)
        if took_over is not None:
            self.get_logger().warn(took_over)
        if safe:
            n = self.stepper.n_joints
            effort = (self.model.gravity(self.state[:n])  # type: ignore[attr-defined]
                      if self.safe_effort == 'gravity' else np.zeros(n))
            self.applied = self.stepper.saturate(effort)
        if self.tick > 0:
            self.state = self.stepper.step(self.protocol.t_ns - self.stepper.period_ns,
                                           self.state, self.applied)
        self._publish_tick()
        if not self.protocol.period_ended():
            self._finish()
            return False
        return True

    # -- supervision ---------------------------------------------------------------------------
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'relay':
                for kv in status.values:
                    if kv.key == 'relayed':
                        self.protocol.relay_reported(int(kv.value), time.monotonic())

    def _check_deadline(self) -> None:
        late = self.protocol.deadline_missed(time.monotonic())
        if late is not None and not self.finished.done():
            self._fail(late)

    def _publish_diagnostics(self, level: bytes, message: str, *,
                             statistics: bool = True) -> None:
        wall = max(time.monotonic() - self.started_wall, 1e-9) if self.started_wall else 0.0
        values = {**self.protocol.status_values(wall, statistics=statistics), **self.os_grants}
        self.diag_pub.publish(diagnostic_array('plant', message, values,
                                               level=level, stamp_ns=self.protocol.t_ns))

    def period_statistics(self) -> dict[str, float]:
        """Realtime: achieved rate (Hz) and the wall-clock period's percentiles (microseconds)."""
        return self.protocol.period_statistics()

    def _publish_status(self) -> None:
        if not self.finished.done():
            # without the period statistics: walking every period so far would stall the
            # realtime steps once a second (milliseconds after a minute at 1 kHz)
            self._publish_diagnostics(DiagnosticStatus.OK, 'running' if self.started_wall
                                      else 'waiting for endpoints', statistics=False)

    def _finish(self) -> None:
        if self.finished.done():
            return
        wall = time.monotonic() - self.started_wall
        self.wall_seconds = wall
        self._publish_diagnostics(DiagnosticStatus.OK, 'finished')
        for line in self.protocol.summary(wall):
            self.get_logger().info(line)
        self.finished.set_result(True)

    def _fail(self, reason: str) -> None:
        if self.finished.done():
            return
        self.error = reason
        self.get_logger().error(reason)
        self._publish_diagnostics(DiagnosticStatus.ERROR, reason)
        self.finished.set_result(False)


#: Wall seconds the plant waits, in all, for its readers to acknowledge the last samples.
ACK_DEADLINE_S = 25.0


def _request_realtime(node: PlantNode, latency: CpuLatencyRequest) -> None:
    """Realtime, own process: SCHED_FIFO for this (the pacing) thread and the CPU latency
    request; each outcome is logged and goes into the plant's /diagnostics."""
    for key, grant in request_realtime(node.realtime_priority, latency).items():
        node.os_grants[key] = grant_text(grant)
        if grant.requested and not grant.granted:
            node.get_logger().warn(f'{grant.requested} not granted: {grant.detail}; the '
                                   'period steps may come late')
        elif grant.granted:
            node.get_logger().info(f'realtime: {grant.detail}')


def _run(node: PlantNode) -> int:
    """Spin until the run ends; a runtime fault fails it. Exit code 0 = completed, 1 = failed.

    Realtime: this thread paces the steps itself (:func:`delay_plant.spinning.spin_paced`),
    under SCHED_FIFO and with the CPU latency request when the operating system grants them.
    """
    latency = CpuLatencyRequest(node.cpu_dma_latency)
    loop = None
    if node.mode == 'realtime':
        node.paced = True

        def loop(executor: Any) -> None:
            # after the executor exists: threads it starts do not inherit SCHED_FIFO
            _request_realtime(node, latency)
            spin_paced(executor, node.finished.done, node.realtime_next_due, node._realtime_step,
                       busy_wait=node.busy_wait_s)
    try:
        spin_node_until(node, node.finished.done, loop=loop)
    except (PlantError, ValueError) as exc:  # a runtime fault: report it like any failure
        node._fail(f'runtime error: {exc}')
    finally:
        latency.release()
    ok = bool(node.finished.done() and node.finished.result())
    if not node.context.ok():  # stopped by a signal or a shutdown: nothing to acknowledge
        return 0 if ok else 1
    try:
        # Let reliable readers acknowledge the last samples (and the 'finished' status the
        # recorder closes the bag on) before the publishers go away. On a loaded machine a
        # reader's DDS threads can be starved for seconds, so wait in short slices up to
        # ACK_DEADLINE_S in all (at once when everything is acknowledged).
        deadline = time.monotonic() + ACK_DEADLINE_S
        for pub in (node.diag_pub, node.clock_pub, node.state_pub, node.truth_pub):
            while pub is not None and node.context.ok() and \
                    not pub.wait_for_all_acked(Duration(seconds=0.5)):
                if time.monotonic() > deadline:
                    node.get_logger().warn('a reader did not acknowledge the last samples '
                                           f'within {ACK_DEADLINE_S:g} s')
                    break
    except (KeyboardInterrupt, ExternalShutdownException, _rclpy.RCLError):
        pass  # stopped while waiting (the context is gone): nothing left to acknowledge
    return 0 if ok else 1


def main(args: Sequence[str] | None = None) -> int:
    """Entry point: ``python -m delay_plant.plant_node --ros-args -p duration:=10.0``."""
    return run_node('plant', PlantNode, _run, args=args,
                    refuse=(PlantError, ParameterException, ValueError),
                    refuse_while_running=False, interrupted=1)


if __name__ == '__main__':
    sys.exit(main())
