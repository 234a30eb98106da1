"""The law registry (delay_controller.registry) is the one list of laws: every law builds with
its defaults for each model it supports, and the node, the CLI and the launcher read it."""

from __future__ import annotations

import numpy as np
import pytest

from delay_controller.errors import LawError
from delay_controller.laws.base import Command, Measurement, tracking_error
from delay_controller.registry import (
    LAW_PARAMETERS,
    LAWS,
    MODEL_TYPES,
    law_defaults,
    law_names,
    law_spec,
    make_law,
    parameter_table,
    per_joint_parameters,
)
from delay_plant.models import make_model


@pytest.mark.parametrize('name', law_names())
def test_every_law_builds_with_its_defaults_for_each_model(name: str) -> None:
    spec = law_spec(name)
    for model_name in spec.models:
        model = make_model(model_name)
        law = make_law(name, model, {})
        assert law.name == name
        n = len(model.joint_names)
        command = law.step(0, Measurement(0, np.zeros(n), np.zeros(n)))
        assert isinstance(command, Command) and command.effort.shape == (n,)
        assert np.all(np.isfinite(command.effort))
    for model_name in set(MODEL_TYPES) - set(spec.models):
        with pytest.raises(LawError, match='needs the'):
            make_law(name, make_model(model_name), {})


def test_registry_entries_are_consistent() -> None:
    assert tuple(LAWS) == law_names()
    assert LAW_PARAMETERS == sorted({p.name for s in LAWS.values() for p in s.parameters})
    table = parameter_table()             # one type per name across laws (raises otherwise)
    assert sorted(table) == LAW_PARAMETERS
    for spec in LAWS.values():
        assert spec.needs_rate == ('rate_hz' in law_defaults(spec.name))
        for p in spec.parameters:
            if p.type == 'float_list':
                assert isinstance(p.default, list)
            elif p.type == 'float':
                assert isinstance(p.default, float)
            else:
                assert isinstance(p.default, str)
            if p.per_joint:
                assert p.type == 'float_list'
    assert per_joint_parameters() == {'kp', 'kd', 'k1', 'k2', 'trajectory_start',
                                      'trajectory_goal', 'trajectory_v_max', 'trajectory_a_max',
                                      'effort_limit'}
    with pytest.raises(LawError, match='unknown controller'):
        law_spec('magic')


def test_defaults_are_copies() -> None:
    defaults = law_defaults('computed_torque')
    defaults['kp'].append(1.0)
    assert law_defaults('computed_torque')['kp'] == [16.0, 16.0]


def test_tracking_error_is_q_minus_q_r() -> None:
    np.testing.assert_array_equal(tracking_error([1.0, 0.0], [0.25, 0.5]), [0.75, -0.5])
    with pytest.raises(LawError, match='q_r'):
        tracking_error([0.0], [np.nan])


def test_the_node_declares_the_registry_parameters(ros_context) -> None:
    from delay_controller.controller_node import ControllerNode
    node = ControllerNode(context=ros_context)
    try:
        declared = {name for name in LAW_PARAMETERS if node.has_parameter(name)}
        assert declared == set(LAW_PARAMETERS)
        kinds = {'float_list': 'double_array', 'float': 'double', 'str': 'string'}
        for name, (kind, description, _) in parameter_table().items():
            value = node.get_parameter(name)
            assert value.type_.name.lower() == kinds[kind]
            assert description in node.describe_parameter(name).description
    finally:
        node.destroy_node()


@pytest.mark.parametrize('command', ['run', 'sim'])
def test_the_cli_choices_are_the_registry_names(command: str, capsys) -> None:
    from delay_tools.cli.main import main
    with pytest.raises(SystemExit) as exc:
        main([command, '--controller', 'no_such_law'])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    listed = err[err.index('(choose from ') + len('(choose from '):].split(')')[0]
    assert tuple(name.strip(" '") for name in listed.split(',')) == law_names()
