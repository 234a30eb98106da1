"""The loop's four nodes in one process over real DDS: bag == offline simulator, determinism."""

from __future__ import annotations

import random
import time
from pathlib import Path

import numpy as np
import pytest
from graph_harness import record_run, run_graph

from delay_controller.controller_node import ControllerNode
from delay_tools.bags.reader import read_messages
from delay_tools.bags.signals import load_signals
from delay_tools.loop.scenario import Scenario
from delay_tools.loop.simulator import simulate

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

SCENARIO = Scenario(duration=2.0, delay=0.1)
TICK_TOPICS = ('/clock', '/joint_states', '/joint_states/delayed', '/joint_command', '/reference')


def message_data(bag: Path) -> dict[str, list[bytes]]:
    """Per topic, the CDR bytes of every message in order (/diagnostics holds wall times)."""
    out: dict[str, list[bytes]] = {}
    for msg in read_messages(bag):
        if msg.topic != '/diagnostics':
            out.setdefault(msg.topic, []).append(bytes(msg.data))
    return out


@pytest.fixture(scope='module')
def graph_bag(tmp_path_factory) -> Path:
    return record_run(SCENARIO, tmp_path_factory.mktemp('graph') / 'run_a')


def test_bag_counts_one_message_per_tick(graph_bag: Path) -> None:
    signals = load_signals(graph_bag)
    ticks = SCENARIO.ticks + 1
    for topic in TICK_TOPICS:
        assert signals.counts[topic] == ticks, topic
    assert signals.plant_diagnostics['message'] == 'finished'
    assert int(signals.plant_diagnostics['ticks_published']) == ticks


def test_bag_equals_offline_simulation(graph_bag: Path) -> None:
    sim = simulate(SCENARIO)
    signals = load_signals(graph_bag)
    states = signals.series['/joint_states']
    np.testing.assert_array_equal(states.stamp_ns, sim.stamp_ns)
    np.testing.assert_allclose(states.position, sim.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states.velocity, sim.velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states.effort, sim.applied_effort, rtol=0, atol=1e-9)
    delayed = signals.series['/joint_states/delayed']
    np.testing.assert_array_equal(delayed.stamp_ns, sim.delayed_stamp_ns)
    np.testing.assert_allclose(delayed.position, sim.delayed_position, rtol=0, atol=1e-9)
    command = signals.series['/joint_command']
    np.testing.assert_array_equal(command.stamp_ns, sim.stamp_ns)
    np.testing.assert_allclose(command.effort, sim.command, rtol=0, atol=1e-9)
    reference = signals.series['/reference']
    np.testing.assert_allclose(reference.position, sim.reference_position, rtol=0, atol=1e-12)
    # The run is not trivial: the arm moved and the relay really delayed.
    assert np.ptp(states.position[:, 0]) > 0.5
    lag = states.stamp_ns - delayed.stamp_ns
    assert lag[-1] == SCENARIO.delay_ns


def test_delayed_stamps_lag_by_exactly_d(graph_bag: Path) -> None:
    delayed = load_signals(graph_bag).series['/joint_states/delayed']
    ticks = np.arange(SCENARIO.ticks + 1) * 1_000_000
    expected = np.maximum(ticks - SCENARIO.delay_ns, 0)
    np.testing.assert_array_equal(delayed.stamp_ns, expected)


class JitteryController(ControllerNode):
    """A controller whose callbacks sleep at random: deliveries interleave differently."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._rng = random.Random()

    def _on_clock(self, msg) -> None:
        if self._rng.random() < 0.05:
            time.sleep(self._rng.random() * 0.003)
        super()._on_clock(msg)

    def _on_delayed(self, msg) -> None:
        if self._rng.random() < 0.05:
            time.sleep(self._rng.random() * 0.003)
        super()._on_delayed(msg)


def test_rerun_is_bit_identical_even_with_perturbed_timing(graph_bag: Path, tmp_path: Path,
                                                           ros_context) -> None:
    bag_b = tmp_path / 'run_b'
    nodes = run_graph(ros_context, SCENARIO, bag_b, node_classes={'controller': JitteryController},
                      separate=('controller',))
    assert nodes['plant'].finished.result() is True, nodes['plant'].error
    a = message_data(graph_bag)
    b = message_data(bag_b)
    assert sorted(a) == sorted(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        assert a[topic] == b[topic], f'{topic} differs between the two runs'


def test_recorder_taking_in_batches_records_the_same_bytes(graph_bag: Path, tmp_path: Path,
                                                           ros_context) -> None:
    """The bench's in-process case: the recorder in no executor, its batch take between the
    graph's callbacks. Every message of every tick, the same bytes, and the publish times are
    the senders' (message info), not the header stamps."""
    bag = tmp_path / 'batch'
    nodes = run_graph(ros_context, SCENARIO, bag, batch_recorder=True)
    assert nodes['plant'].finished.result() is True, nodes['plant'].error
    assert nodes['recorder'].check['ok'], nodes['recorder'].check
    a, b = message_data(graph_bag), message_data(bag)
    for topic in TICK_TOPICS:
        assert len(b[topic]) == SCENARIO.ticks + 1, topic
        assert a[topic] == b[topic], f'{topic} differs'
    publish = [m.publish_time_ns for m in read_messages(bag) if m.topic == '/joint_states']
    assert publish[0] > 10**18  # the sender's wall-clock source time (ns since 1970) ...
    stamped = [m.publish_time_ns for m in read_messages(graph_bag) if m.topic == '/joint_states']
    assert stamped[-1] == SCENARIO.ticks * 1_000_000  # ... where the callbacks give the stamp
    assert all(later >= earlier for earlier, later in zip(publish, publish[1:]))


def test_jitter_and_dropout_channel_through_the_graph_equals_the_simulator(tmp_path: Path,
                                                                             ros_context) -> None:
    channel = {'kind': 'gamma', 'delay_min': 0.05, 'delay_max': 0.2, 'gamma_shape': 2.0,
               'dropout': 'gilbert_elliott', 'p_good_to_bad': 0.05, 'p_bad_to_good': 0.3,
               'loss_bad': 0.9, 'seed': 7}
    scenario = Scenario(duration=1.0, delay=0.1, channel=channel,
                        controller_params={'reference_time': 'stamp'})
    nodes = run_graph(ros_context, scenario, tmp_path / 'jitter')
    assert nodes['plant'].finished.result() is True, nodes['plant'].error
    sim = simulate(scenario)
    delayed = load_signals(tmp_path / 'jitter').series['/joint_states/delayed']
    np.testing.assert_array_equal(delayed.stamp_ns, sim.delayed_stamp_ns)
    states = load_signals(tmp_path / 'jitter').series['/joint_states']
    np.testing.assert_allclose(states.position, sim.position, rtol=0, atol=1e-9)
    relay = nodes['relay']
    assert relay.channel.dropped > 0 and relay.line.superseded > 0
    age = (sim.stamp_ns - sim.delayed_stamp_ns)[300:] * 1e-9
    assert age.min() >= 0.05 - 1e-9


def test_command_path_relay_adds_an_input_delay_and_matches_the_simulator(tmp_path: Path,
                                                                         ros_context) -> None:
    scenario = Scenario(duration=1.0, delay=0.05, command_delay=0.03)
    nodes = run_graph(ros_context, scenario, tmp_path / 'roundtrip')
    assert nodes['plant'].finished.result() is True, nodes['plant'].error
    assert nodes['recorder'].check['ok'], nodes['recorder'].check
    signals = load_signals(tmp_path / 'roundtrip')
    sim = simulate(scenario)
    states = signals.series['/joint_states']
    np.testing.assert_allclose(states.position, sim.position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(states.effort, sim.applied_effort, rtol=0, atol=1e-9)
    commands = signals.series['/joint_command']
    released = signals.series['/joint_command/delayed']
    assert len(released.stamp_ns) == len(commands.stamp_ns) == scenario.ticks + 1
    # round trip: the command applied at tick t was computed at t - 30 ms from a measurement
    # taken at t - 30 ms - 50 ms.
    ticks = commands.stamp_ns
    np.testing.assert_array_equal(released.stamp_ns, np.maximum(ticks - 30_000_000, 0))
    measured = signals.series['/joint_states/delayed'].stamp_ns
    round_trip = ticks[100:] - measured[np.searchsorted(ticks, released.stamp_ns[100:])]
    assert set(round_trip.tolist()) == {80_000_000}
