"""The batched simulator equals the single-scenario one, scenario by scenario."""

from __future__ import annotations

import numpy as np
import pytest

from delay_tools.loop.batch import batch_groups, simulate_batch, unbatchable_reason
from delay_tools.loop.scenario import default_scenario
from delay_tools.loop.simulator import simulate

FIELDS = ('position', 'true_position', 'velocity', 'applied_effort', 'delayed_position',
          'delayed_velocity', 'command', 'reference_position', 'reference_velocity',
          'reference_acceleration')


def _mixed():
    base = default_scenario().replace(duration=1.5)
    cases = [(0.0, 25.0, 10.0, 0, 'now', (0.0, 0.0), 50.0, {}, {}, 0.0),
             (0.05, 9.0, 6.0, 1, 'now', (0.1, -0.2), 50.0,
              {'kind': 'uniform', 'jitter': 0.02, 'order': 'overtake'}, {}, 0.0),
             (0.1234567, 16.0, 8.0, 2, 'stamp', (0.0, 0.3), 5.0,
              {'kind': 'gamma', 'delay_min': 0.05, 'dropout': 'bernoulli',
               'drop_probability': 0.2}, {'kind': 'white', 'amplitude': 0.01, 'seed': 4}, 0.0),
             (0.2, 100.0, 20.0, 3, 'now', (0.0, 0.0), 50.0, {}, {}, 0.0),  # unstable
             (0.0005, 36.0, 12.0, 4, 'stamp', (-0.4, 0.0), 20.0,
              {'dropout': 'gilbert_elliott', 'p_good_to_bad': 0.1, 'p_bad_to_good': 0.3},
              {'kind': 'chirp', 'amplitude': 0.02, 'windows': [[0.2, 1.0]]}, 0.0),
             (0.03, 16.0, 8.0, 5, 'now', (0.0, 0.0), 50.0, {'kind': 'uniform', 'jitter': 0.01},
              {}, 0.012)]
    return [base.replace(delay=d, initial_position=q0, effort_limit=(lim, lim),
                         controller_params={**base.controller_params, 'kp': [kp, kp + 1.0],
                                            'kd': [kd, kd], 'reference_time': rt},
                         channel={'seed': seed, **channel}, noise=noise, command_delay=cd)
            for d, kp, kd, seed, rt, q0, lim, channel, noise, cd in cases]


def test_mixed_batch_equals_single_scenario_simulator() -> None:
    scenarios = _mixed()
    # reference_time is a law parameter shared by a batch: two groups
    groups = batch_groups(scenarios)
    assert sorted(len(g) for g in groups) == [2, 4]
    worst = 0.0
    for group in groups:
        batch = simulate_batch([scenarios[i] for i in group])
        for b, i in enumerate(group):
            single = simulate(scenarios[i])
            mine = batch.result(b)
            assert np.array_equal(single.stamp_ns, mine.stamp_ns)
            assert np.array_equal(single.delayed_stamp_ns, mine.delayed_stamp_ns)
            for name in FIELDS:
                diff = float(np.max(np.abs(getattr(single, name) - getattr(mine, name))))
                assert diff <= 1e-12, (i, name, diff)
                worst = max(worst, diff)
    # the unstable one really grew (the comparison covers a diverging trajectory too)
    assert float(np.max(np.abs(simulate(scenarios[3]).tracking_error))) > 1.0


def test_what_is_not_batched_says_why() -> None:
    base = default_scenario()
    assert unbatchable_reason(base) is None
    assert unbatchable_reason(base.replace(channel={'kind': 'uniform', 'jitter': 0.01})) is None
    assert unbatchable_reason(base.replace(controller='pd', controller_params={})) == \
        'law pd is not batched'
    assert unbatchable_reason(base.replace(model='motor_joints', controller='pd',
                                           controller_params={})) == \
        'model motor_joints is not batched'
    with pytest.raises(ValueError, match='not batchable'):
        simulate_batch([base.replace(controller='pd', controller_params={})])


def test_batch_memory_is_delay_steps_not_ticks_without_recording() -> None:
    base = default_scenario().replace(duration=0.5)
    batch = simulate_batch([base, base.replace(delay=0.02)], record=False)
    assert batch.position.shape == (1, 2, 2)
    full = simulate(base.replace(delay=0.02))
    assert np.max(np.abs(batch.position[0, 1] - full.position[-1])) <= 1e-12
