"""Channel models through the ROS graph: the delays measured in the bag follow the model."""

from __future__ import annotations

from pathlib import Path

import pytest
from graph_harness import run_graph

from delay_tools.analysis.analyze import analyze_bag
from delay_tools.bags.reader import read_messages
from delay_tools.loop.scenario import Scenario

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

D = 0.1


def run(ros_context, tmp_path: Path, name: str, channel: dict) -> tuple[Path, dict]:
    scenario = Scenario(duration=3.0, delay=D, channel=channel,
                        controller_params={'reference_time': 'stamp'})
    bag = tmp_path / name
    nodes = run_graph(ros_context, scenario, bag)
    assert nodes['plant'].finished.result() is True, nodes['plant'].error
    return bag, analyze_bag(bag).summary['delay']


def test_uniform_jitter_in_the_bag(ros_context, tmp_path: Path) -> None:
    _, delay = run(ros_context, tmp_path, 'uniform', {
        'kind': 'uniform', 'jitter': 0.02, 'delay_min': 0.085, 'delay_max': 0.115, 'seed': 1})
    assert delay['min'] >= 0.085 - 1e-9 and delay['max'] <= 0.115 + 1e-9 + 0.001
    # each released sample was the newest due: mean of the released ages, not of the draws
    assert 0.085 <= delay['mean'] <= 0.11


def test_gamma_jitter_in_the_bag(ros_context, tmp_path: Path) -> None:
    _, delay = run(ros_context, tmp_path, 'gamma', {
        'kind': 'gamma', 'delay_min': 0.05, 'delay_max': 0.2, 'gamma_shape': 2.0, 'seed': 2})
    assert delay['min'] >= 0.05 - 1e-9 and delay['max'] <= 0.2 + 0.001


def test_bernoulli_dropout_rate_in_the_bag(ros_context, tmp_path: Path) -> None:
    bag, delay = run(ros_context, tmp_path, 'bernoulli', {
        'dropout': 'bernoulli', 'drop_probability': 0.2, 'seed': 3})
    due = 3001 - int(D * 1000)          # samples due before the last tick
    assert delay['dropped'] / due == pytest.approx(0.2, abs=0.03)
    assert delay['min'] == delay['p50'] == pytest.approx(D)  # released ones keep exactly d


def test_gilbert_elliott_losses_are_bursty_in_the_bag(ros_context, tmp_path: Path) -> None:
    bag, delay = run(ros_context, tmp_path, 'ge', {
        'dropout': 'gilbert_elliott', 'p_good_to_bad': 0.02, 'p_bad_to_good': 0.2,
        'loss_bad': 0.9, 'seed': 4})
    due = 3001 - int(D * 1000)
    expected = 0.02 / (0.02 + 0.2) * 0.9
    assert delay['dropped'] / due == pytest.approx(expected, abs=0.04)


def test_same_seed_same_bag_other_seed_other_bag(ros_context, tmp_path: Path) -> None:
    channel = {'kind': 'uniform', 'jitter': 0.01, 'dropout': 'bernoulli',
               'drop_probability': 0.1}

    def data(bag: Path) -> list[bytes]:
        return [bytes(m.data) for m in read_messages(bag) if m.topic == '/joint_states/delayed']
    a, _ = run(ros_context, tmp_path, 'a', {**channel, 'seed': 9})
    b, _ = run(ros_context, tmp_path, 'b', {**channel, 'seed': 9})
    c, _ = run(ros_context, tmp_path, 'c', {**channel, 'seed': 10})
    assert data(a) == data(b)
    assert data(a) != data(c)
