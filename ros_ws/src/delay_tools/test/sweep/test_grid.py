"""Grid expansion and how a point becomes a scenario."""

from __future__ import annotations

import pytest

from delay_tools.errors import SweepError
from delay_tools.loop.scenario import default_scenario
from delay_tools.sweep.grid import apply_point, expand, parse_axis, scenario_hash


def test_ranges_lists_products_and_zips() -> None:
    assert parse_axis('delay=0.05:0.30:0.05').values == (0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
    assert parse_axis('kp=9,16,25').values == (9, 16, 25)
    points = expand([parse_axis('delay=0.1,0.2'), parse_axis('kp=9,16,25'),
                     parse_axis('kd=6,8,10', zipped=True)])
    assert len(points) == 6
    assert points[0] == {'delay': 0.1, 'kp': 9, 'kd': 6}
    assert points[-1] == {'delay': 0.2, 'kp': 25, 'kd': 10}
    with pytest.raises(SweepError, match='has 2 values'):
        expand([parse_axis('kp=9,16,25'), parse_axis('kd=6,8', zipped=True)])
    with pytest.raises(SweepError):
        parse_axis('delay=0.3:0.1:0.1')


def test_keys_land_where_the_scenario_keeps_them() -> None:
    base = default_scenario()
    s = apply_point(base, {'delay': 0.2, 'kp': 9.0, 'jitter': 0.01, 'kind': 'uniform',
                           'model_params.m2': 1.1, 'controller_model_params.m2': 1.2},
                    seed=3)
    assert s.delay == 0.2 and s.controller_params['kp'] == 9.0
    assert s.channel == {'jitter': 0.01, 'kind': 'uniform', 'seed': 3}
    assert s.model_params == {'m2': 1.1} and s.controller_model_params == {'m2': 1.2}
    w = apply_point(base, {'wn': 3.0})
    assert w.controller_params['kp'] == [9.0, 9.0] and w.controller_params['kd'] == [6.0, 6.0]
    assert scenario_hash(w) == scenario_hash(apply_point(base, {'wn': 3.0}))
    assert scenario_hash(w) != scenario_hash(s)
    pd = apply_point(base, {'controller': 'pd', 'model': 'motor_joints', 'kp': 5.0})
    assert (pd.controller, pd.model, pd.controller_params) == ('pd', 'motor_joints', {'kp': 5.0})
    with pytest.raises(SweepError):
        apply_point(base, {'drop_probability': 2.0})
