"""The channel parameter table, command-line scenario overrides and domain reservation (no ROS)."""

from __future__ import annotations

import argparse
import dataclasses
import os

import pytest

from delay_tools.cli.options import add_channel_arguments, channel_options, given, per_joint
from delay_tools.errors import ScenarioError
from delay_tools.launch.domains import ensure_domain_id
from delay_tools.launch.parameters import relay_parameters
from delay_tools.loop.channel import (
    CHANNEL_PARAMETERS,
    ChannelModel,
    channel_model_from_ros,
    channel_ros_parameters,
)
from delay_tools.loop.scenario import Scenario, override_scenario


def test_the_table_declares_every_channel_model_field_once() -> None:
    fields = [f.name for f in dataclasses.fields(ChannelModel)]
    assert sorted(p.field for p in CHANNEL_PARAMETERS) == sorted(fields)
    assert len({p.name for p in CHANNEL_PARAMETERS}) == len(CHANNEL_PARAMETERS)
    defaults = ChannelModel()
    for p in CHANNEL_PARAMETERS:
        assert p.to_model(p.default) == getattr(defaults, p.field)
        assert isinstance(p.default, p.type)


@pytest.mark.parametrize('model', [
    ChannelModel(),
    ChannelModel(kind='gamma', delay=0.12, delay_min=0.05, delay_max=0.3, seed=7),
    ChannelModel(kind='uniform', jitter=0.01, dropout='gilbert_elliott', p_good_to_bad=0.02,
                 order='overtake'),
])
def test_ros_parameters_round_trip(model: ChannelModel) -> None:
    values = channel_ros_parameters(model)
    assert channel_model_from_ros(values) == model
    assert values['delay_max'] == (-1.0 if model.delay_max == float('inf') else model.delay_max)
    assert isinstance(values['seed'], int)


def test_relay_parameters_are_the_table_plus_the_mode() -> None:
    params = relay_parameters(Scenario(delay=0.2, channel={'kind': 'uniform', 'jitter': 0.01}),
                              'realtime')
    assert set(params) == {p.name for p in CHANNEL_PARAMETERS} | {'mode'}
    assert params['mode'] == 'realtime' and params['delay'] == 0.2
    assert params['channel'] == 'uniform' and params['jitter'] == 0.01


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_channel_arguments(parser)
    return parser.parse_args(argv)


def test_channel_options_map_option_names_to_model_fields() -> None:
    args = _parse(['--channel', 'gamma', '--delay-min', '0.05', '--seed', '3',
                   '--channel-param', 'p_good_to_bad=0.02', '--channel-param', 'dropout=bernoulli'])
    assert channel_options(args) == {'kind': 'gamma', 'delay_min': 0.05, 'seed': 3,
                                     'p_good_to_bad': 0.02, 'dropout': 'bernoulli'}
    assert channel_options(_parse([])) == {}
    with pytest.raises(ValueError, match='--channel-param expects KEY=VALUE'):
        channel_options(_parse(['--channel-param', 'jitter']))


def test_per_joint_and_given() -> None:
    assert per_joint('1,2.5') == [1.0, 2.5]
    assert per_joint(None) is None
    assert given(a=None, b=0, c='x') == {'b': 0, 'c': 'x'}


def test_override_scenario_keeps_what_was_not_given() -> None:
    base = Scenario(controller_params={'kp': [4.0, 4.0]}, channel={'kind': 'uniform',
                                                                   'jitter': 0.01})
    assert override_scenario(base) == base
    changed = override_scenario(base, duration=2.0, delay=0.2, rate_hz=500.0,
                                controller_params={'kd': [3.0, 3.0]}, channel={'seed': 5},
                                command_delay=0.01)
    assert (changed.duration, changed.delay, changed.rate_hz, changed.command_delay) == \
        (2.0, 0.2, 500.0, 0.01)
    assert changed.controller_params == {'kp': [4.0, 4.0], 'kd': [3.0, 3.0]}
    assert changed.channel == {'kind': 'uniform', 'jitter': 0.01, 'seed': 5}


def test_another_law_drops_the_scenarios_gains() -> None:
    base = Scenario(controller_params={'kp': [4.0, 4.0]})
    assert override_scenario(base, controller='pd').controller_params == {}
    assert override_scenario(base, controller='pd', controller_params={'reference_time': 'now'}
                             ).controller_params == {'reference_time': 'now'}
    same = override_scenario(base, controller=base.controller)
    assert same.controller_params == {'kp': [4.0, 4.0]}


def test_override_scenario_checks_the_channel() -> None:
    with pytest.raises(ScenarioError, match='channel'):
        override_scenario(Scenario(), channel={'kind': 'pareto'})


def test_ensure_domain_id_keeps_the_users(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', '77')
    assert ensure_domain_id() == '77'
    assert os.environ['ROS_DOMAIN_ID'] == '77'
