"""Bad input never gives a traceback (issue 12, class 4): the scenario schema, table-driven.

Bad values are generated from the schema itself (:data:`SCENARIO_FIELDS`, the channel's
:data:`CHANNEL_PARAMETERS`, the noise model's fields): for every numeric field non-finite,
overflowing, negative, out-of-range and wrong-type values; for every field every other type.
Each must raise :class:`ScenarioError` (never TypeError / OverflowError / ValueError), from a
mapping and from a YAML file alike.
"""

from __future__ import annotations

import math

import pytest
import yaml

from delay_tools.errors import ScenarioError
from delay_tools.loop.channel import CHANNEL_PARAMETERS
from delay_tools.loop.scenario import SCENARIO_FIELDS, Scenario

#: One value of every YAML type.
TYPES = {'str': 'abc', 'list': [1.0, 2.0], 'mapping': {'a': 1.0}, 'bool': True, 'null': None,
         'int': 3, 'float': 2.5, 'nested': [[1.0], {'x': 1}]}
ACCEPTED_TYPES = {'float': {'int', 'float'}, 'int': {'int'}, 'str': {'str'},
                  'floats': {'list', 'int', 'float'}, 'mapping': {'mapping'},
                  'optional_str': {'str', 'null'}, 'optional_mapping': {'mapping', 'null'}}


def numeric_bad_values(spec) -> list[object]:
    values: list[object] = [math.inf, -math.inf, math.nan, 1e308, -1e308, 10**20]
    if spec.range is None or spec.range[0] >= 0:
        values.append(-1)
    if spec.range is not None:
        low, high = spec.range
        values += [low - 1, high * 10 + 1]
    if spec.kind == 'int':
        values.append(1.5)
    return values


def bad_cases() -> list[tuple[str, object]]:
    cases = []
    for name, spec in SCENARIO_FIELDS.items():
        for tname, value in TYPES.items():
            if tname not in ACCEPTED_TYPES[spec.kind]:
                cases.append((name, value))
        if spec.kind in ('float', 'int'):
            cases += [(name, v) for v in numeric_bad_values(spec)]
        if spec.kind == 'floats':
            cases += [(name, [v, 0.0]) for v in numeric_bad_values(spec)]
            cases += [(name, []), (name, ['a', 0.0]), (name, [[1.0], 0.0])]
        if spec.kind.endswith('mapping'):
            cases += [(name, {'k': math.inf}), (name, {'k': math.nan}), (name, {1: 1.0}),
                      (name, {'k': {'deep': 1.0}}), (name, {'k': [1.0, math.inf]})]
    return cases


CASES = bad_cases()


@pytest.mark.parametrize('name,value', CASES, ids=[f'{n}={v!r}'[:60] for n, v in CASES])
def test_every_bad_field_value_is_a_scenario_error(name, value, tmp_path) -> None:
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict({name: value})
    assert name in str(err.value) or 'channel' in str(err.value) or 'noise' in str(err.value)
    if isinstance(value, float) and math.isnan(value):
        return  # YAML has .nan but PyYAML dumps it fine; covered by the mapping case
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump({name: value}))
    with pytest.raises(ScenarioError):
        Scenario.from_yaml(path)


def channel_cases() -> list[tuple[str, object]]:
    cases = []
    for p in CHANNEL_PARAMETERS:
        if p.name == 'delay':
            continue
        if p.type is str:
            cases += [(p.field, v) for v in (1.0, [1], {'a': 1}, 'bogus')]
            continue
        cases += [(p.field, v) for v in ('abc', [1.0], {'a': 1.0}, math.inf, math.nan, 10**20,
                                         1e308)]
        if p.range is not None and not p.none_below_zero:
            cases.append((p.field, p.range[0] - 1))
    return cases


CHANNEL_CASES = channel_cases()


@pytest.mark.parametrize('key,value', CHANNEL_CASES,
                         ids=[f'{k}={v!r}'[:60] for k, v in CHANNEL_CASES])
def test_every_bad_channel_value_is_a_scenario_error(key, value) -> None:
    with pytest.raises(ScenarioError, match='channel'):
        Scenario.from_dict({'channel': {key: value}})


NOISE_CASES = [(k, v) for k in ('amplitude', 'f0', 'f1', 'seed')
               for v in ('abc', [1.0], math.inf, math.nan, -1, 1e308)] + \
    [('windows', v) for v in ('abc', [[1.0]], [['a', 'b']], 5, [[2.0, 1.0]])] + \
    [('kind', v) for v in ('bogus', 1.0)] + [('unknown', 1.0)]


@pytest.mark.parametrize('key,value', NOISE_CASES, ids=[f'{k}={v!r}' for k, v in NOISE_CASES])
def test_every_bad_noise_value_is_a_scenario_error(key, value) -> None:
    noise = {'kind': 'white', key: value} if key != 'kind' else {'kind': value}
    with pytest.raises(ScenarioError, match='noise'):
        Scenario.from_dict({'noise': noise})


def test_the_limits_accept_their_own_bounds_and_the_defaults() -> None:
    Scenario()
    Scenario.from_dict({'rate_hz': 1.0, 'duration': 1e-3, 'delay': 3600.0, 'substeps': 1000,
                        'channel': {'seed': 2**31 - 1}})
    assert Scenario.from_dict({'initial_position': 0.5}).initial_position == (0.5,)
