"""Bad input never crashes a node and is never applied: the table of what was tried.

Running nodes get malformed messages over real DDS and must survive, apply nothing and keep
working; bad parameters and files must stop a node or command before it starts, with a message
naming the field. The table is printed at the end of the test (``-s``) and written to the file
named by $BAD_INPUT_TABLE if set.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from delay_controller.controller_node import ControllerNode
from delay_plant.plant_node import PlantNode
from delay_plant.ros_common import loop_qos, stamp_from_ns
from delay_tools.relay_node import RelayNode

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

ROWS: list[tuple[str, str, str]] = []
NAMES = ['joint1', 'joint2']


def js(names=NAMES, position=(0.1, 0.2), velocity=(0.0, 0.0), effort=(), t_ns=0) -> JointState:
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp = stamp_from_ns(t_ns)
    return msg


class Bench:
    """One executor with the node under test and a peer that plays the rest of the graph."""

    def __init__(self, context, node) -> None:
        import rclpy
        self.node = node
        self.peer = rclpy.create_node(f'bad_input_peer_{id(node)}', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.peer)
        self.received: dict[str, list] = {}

    def listen(self, topic: str, msg_type=JointState) -> None:
        self.received[topic] = []
        self.peer.create_subscription(msg_type, topic, self.received[topic].append, loop_qos())

    def publisher(self, topic: str, msg_type=JointState):
        return self.peer.create_publisher(msg_type, topic, loop_qos())

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout: float = 20.0) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < end, 'timed out'
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


def test_plant_refuses_bad_commands(ros_context) -> None:
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('duration', value=0.002), Parameter('min_clock_subscribers', value=0),
        Parameter('command_timeout', value=60.0)])
    bench = Bench(ros_context, plant)
    bench.listen('/joint_states')
    cmd = bench.publisher('/joint_command')
    try:
        bench.spin_until(lambda: bench.received['/joint_states'])
        cases = [
            ('plant /joint_command', 'one effort for two joints', js(effort=[1.0])),
            ('plant /joint_command', 'three efforts for two joints', js(effort=[1.0, 2.0, 3.0])),
            ('plant /joint_command', 'unknown joint name', js(names=['joint1', 'elbow'],
                                                              effort=[1.0, 2.0])),
            ('plant /joint_command', 'duplicate joint names', js(names=['joint1', 'joint1'],
                                                                 effort=[1.0, 2.0])),
            ('plant /joint_command', 'no joint names', js(names=[], effort=[1.0, 2.0])),
            ('plant /joint_command', 'NaN effort', js(effort=[math.nan, 0.0])),
            ('plant /joint_command', '+inf effort', js(effort=[math.inf, 0.0])),
            ('plant /joint_command', '-inf effort', js(effort=[0.0, -math.inf])),
            ('plant /joint_command', 'absurd effort 1e300 N m', js(effort=[1e300, 0.0])),
        ]
        for target, what, msg in cases:
            before = plant.rejected
            cmd.publish(msg)
            bench.spin_until(lambda: plant.rejected == before + 1)
            assert plant.tick == 0 and not plant.finished.done()
            ROWS.append((target, what, 'rejected with a logged reason; run goes on'))
        assert len(bench.received['/joint_states']) == 1  # nothing was applied
        for k in range(3):  # valid commands still work afterwards: answer ticks 0, 1, 2
            bench.spin_until(lambda: len(bench.received['/joint_states']) == k + 1)
            cmd.publish(js(effort=[0.0, 0.0], t_ns=k * 1_000_000))
        bench.spin_until(lambda: plant.finished.done())
        assert plant.finished.result() is True and plant.tick == 2
    finally:
        bench.close()


def test_plant_refuses_bad_effort_arrays(ros_context) -> None:
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('duration', value=0.002), Parameter('min_clock_subscribers', value=0),
        Parameter('command_source', value='effort_controller'),
        Parameter('command_timeout', value=60.0)])
    bench = Bench(ros_context, plant)
    bench.listen('/joint_states')
    arr = bench.publisher('/effort_controller/commands', Float64MultiArray)
    try:
        bench.spin_until(lambda: bench.received['/joint_states'])
        arrays = [('length 3 for 2 joints', [1.0, 2.0, 3.0]), ('NaN entry', [math.nan, 1.0]),
                  ('absurd magnitude', [0.0, -1e12])]
        for what, data in arrays:
            before = plant.rejected
            arr.publish(Float64MultiArray(data=data))
            bench.spin_until(lambda: plant.rejected == before + 1)
            assert plant.tick == 0
            ROWS.append(('plant /effort_controller/commands', what,
                         'rejected with a logged reason; run goes on'))
        assert len(bench.received['/joint_states']) == 1  # nothing was applied
    finally:
        bench.close()


def test_realtime_plant_refuses_stale_and_future_commands(ros_context) -> None:
    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='realtime'), Parameter('rate_hz', value=100.0),
        Parameter('duration', value=2.0), Parameter('min_clock_subscribers', value=0),
        Parameter('max_command_age', value=0.5), Parameter('watchdog_periods', value=1000)])
    bench = Bench(ros_context, plant)
    bench.listen('/joint_states')
    cmd = bench.publisher('/joint_command')
    try:
        bench.spin_until(lambda: len(bench.received['/joint_states']) > 100)  # t > 1 s
        for what, t_ns in (('stamp from the future (+100 s)', 100 * 10**9 + plant._t_ns()),
                           ('stamp from the far past (t = 0, age > 0.5 s)', 0)):
            before = plant.rejected
            cmd.publish(js(effort=[30.0, 30.0], t_ns=t_ns))
            bench.spin_until(lambda: plant.rejected == before + 1)
            ROWS.append(('plant /joint_command (realtime)', what,
                         'rejected with a logged reason; run goes on'))
        assert list(plant.applied) == [0.0, 0.0]
        bench.spin_until(lambda: plant.finished.done())
        assert plant.finished.result() is True
    finally:
        bench.close()


def test_controller_refuses_bad_measurements_and_holds_the_last_valid_one(ros_context) -> None:
    ctrl = ControllerNode(context=ros_context)
    bench = Bench(ros_context, ctrl)
    from rosgraph_msgs.msg import Clock
    clock = bench.publisher('/clock', Clock)
    state = bench.publisher('/joint_states/delayed')
    bench.listen('/joint_command')
    try:
        bench.spin_until(lambda: ctrl.command_pub is not None)
        clock.publish(Clock(clock=stamp_from_ns(0)))
        state.publish(js(position=[0.1, 0.2], velocity=[0.0, 0.0]))
        bench.spin_until(lambda: len(bench.received['/joint_command']) == 1)
        good = list(bench.received['/joint_command'][0].effort)
        cases = [
            ('wrong joint names', js(names=['a', 'b'])),
            ('three positions for two joints', js(position=[0.1, 0.2, 0.3])),
            ('missing velocity', js(velocity=[])),
            ('NaN position', js(position=[math.nan, 0.2])),
            ('inf velocity', js(velocity=[math.inf, 0.0])),
            ('absurd position 1e300 rad', js(position=[1e300, 0.0])),
            ('duplicate joint names', js(names=['joint1', 'joint1'])),
        ]
        for k, (what, msg) in enumerate(cases, start=1):
            before = ctrl.rejected
            clock.publish(Clock(clock=stamp_from_ns(0)))  # same tick time: same command expected
            state.publish(msg)
            bench.spin_until(lambda: len(bench.received['/joint_command']) == k + 1)
            assert ctrl.rejected == before + 1
            assert list(bench.received['/joint_command'][-1].effort) == good  # held sample
            ROWS.append(('controller /joint_states/delayed', what,
                         'rejected with a logged reason; last valid measurement held'))
    finally:
        bench.close()


def test_relay_drops_garbage_and_out_of_order_stamps(ros_context) -> None:
    relay = RelayNode(context=ros_context, parameter_overrides=[Parameter('delay', value=0.0)])
    bench = Bench(ros_context, relay)
    bench.listen('/joint_states/delayed')
    raw = bench.publisher('/joint_states')
    try:
        bench.spin_until(lambda: raw.get_subscription_count() > 0 and
                         relay.publisher.get_subscription_count() > 0)
        raw.publish(js(t_ns=5_000_000))
        bench.spin_until(lambda: len(bench.received['/joint_states/delayed']) == 1)
        cases = [('stamp older than the previous one (far past)', js(t_ns=1_000_000)),
                 ('duplicate stamp', js(t_ns=5_000_000))]
        for what, msg in cases:
            before = relay.rejected
            raw.publish(msg)
            bench.spin_until(lambda: relay.rejected == before + 1)
            ROWS.append(('relay /joint_states', what, 'dropped with a logged reason; relay goes on'))
        raw.publish(js(t_ns=6_000_000))
        bench.spin_until(lambda: len(bench.received['/joint_states/delayed']) == 2)
    finally:
        bench.close()


ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def gains_files(tmp_path_factory) -> tuple[Path, Path]:
    """A valid delay_based gains file (written by the LMI tool) and a broken one."""
    folder = tmp_path_factory.mktemp('gains')
    good = folder / 'delay_based.yaml'
    result = subprocess.run([sys.executable, '-m', 'delay_tools', 'gomez', 'solve', '--joint',
                             'all', '--gains-out', str(good)], capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    broken = folder / 'broken.yaml'
    broken.write_text('law: [unclosed\n')
    return good, broken


START_REFUSALS = [
    ('relay parameter', 'negative delay (delay:=-0.1)',
     ['delay_tools.relay_node', '--ros-args', '-p', 'delay:=-0.1'], 'delay'),
    ('relay parameter', 'wrong type (delay:=abc)',
     ['delay_tools.relay_node', '--ros-args', '-p', 'delay:=abc'], 'delay'),
    ('relay parameter', 'unknown channel kind',
     ['delay_tools.relay_node', '--ros-args', '-p', 'channel:=pareto'], 'channel kind'),
    ('relay parameter', 'message type without a header',
     ['delay_tools.relay_node', '--ros-args', '-p', 'message_type:=std_msgs/msg/String'],
     'message_type'),
    ('plant parameter', 'unknown mode', ['delay_plant.plant_node', '--ros-args', '-p',
                                         'mode:=turbo'], 'mode'),
    ('plant parameter', 'rate not a whole ns period (3 Hz)',
     ['delay_plant.plant_node', '--ros-args', '-p', 'rate_hz:=3.0'], 'rate_hz'),
    ('plant parameter', 'initial_position of the wrong length',
     ['delay_plant.plant_node', '--ros-args', '-p', 'initial_position:=[0.0]'],
     'initial_position'),
    ('plant parameter', 'unknown safe_effort',
     ['delay_plant.plant_node', '--ros-args', '-p', 'safe_effort:=panic'], 'safe_effort'),
    ('controller parameter', 'unknown controller',
     ['delay_controller.controller_node', '--ros-args', '-p', 'controller:=magic'], 'controller'),
    ('controller parameter', 'gain vector of the wrong length',
     ['delay_controller.controller_node', '--ros-args', '-p', 'kp:=[1.0,2.0,3.0]'], 'kp'),
    ('recorder parameter', 'no output directory', ['delay_tools.recorder_node'], 'output'),
    ('controller gains file', 'missing gains file',
     ['delay_controller.controller_node', '--ros-args', '-p', 'gains_file:=/nonexistent.yaml'],
     'nonexistent.yaml'),
    ('controller gains file', 'gains of another law (delay_based for computed_torque)',
     ['delay_controller.controller_node', '--ros-args', '-p', 'gains_file:=GAINS'], 'law'),
    ('controller gains file', 'gains of another model (motor_joints for arm2dof)',
     ['delay_controller.controller_node', '--ros-args', '-p', 'controller:=delay_based',
      '-p', 'gains_file:=GAINS'], 'model'),
    ('controller gains file', 'malformed YAML',
     ['delay_controller.controller_node', '--ros-args', '-p', 'gains_file:=BROKEN'], 'YAML'),
]


@pytest.mark.parametrize('target,what,argv,needle', START_REFUSALS,
                         ids=[r[1] for r in START_REFUSALS])
def test_bad_parameters_refuse_to_start(target, what, argv, needle, gains_files) -> None:
    argv = [a.replace('GAINS', str(gains_files[0])).replace('BROKEN', str(gains_files[1]))
            for a in argv]
    result = subprocess.run([sys.executable, '-m', *argv], capture_output=True, text=True,
                            timeout=60, env=dict(os.environ), check=False)
    assert result.returncode != 0
    text = result.stdout + result.stderr
    assert needle in text, text[-2000:]
    assert 'Traceback' not in text
    ROWS.append((target, what, f'refuses to start (exit {result.returncode}), names {needle!r}'))


SCENARIO_FILES = [
    ('missing scenario file', None, 'does not exist'),
    ('malformed YAML', 'duration: [1.0\n', 'not valid YAML'),
    ('unknown field', 'durration: 1.0\n', 'unknown field'),
    ('wrong type', 'duration: abc\n', 'duration must be a number'),
    ('negative delay', 'delay: -1.0\n', 'delay must be >= 0'),
]


@pytest.mark.parametrize('what,text,needle', SCENARIO_FILES, ids=[r[0] for r in SCENARIO_FILES])
def test_bad_scenario_files_are_refused(what, text, needle, tmp_path: Path) -> None:
    path = tmp_path / 'scenario.yaml'
    if text is not None:
        path.write_text(text)
    result = subprocess.run([sys.executable, '-m', 'delay_tools', 'sim', '--scenario', str(path)],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert needle in result.stderr, result.stderr
    ROWS.append(('scenario YAML', what, f'refused (exit 2): {needle!r}'))


def test_zz_print_the_table() -> None:
    """Runs last in this file: prints (and optionally writes) the table of inputs tried."""
    assert len(ROWS) >= 20, ROWS
    lines = ['| target | bad input | behaviour |', '|---|---|---|']
    lines += [f'| {t} | {w} | {b} |' for t, w, b in ROWS]
    table = '\n'.join(lines)
    print('\n' + table)
    out = os.environ.get('BAD_INPUT_TABLE')
    if out:
        Path(out).write_text(table + '\n')
