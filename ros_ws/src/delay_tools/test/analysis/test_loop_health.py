"""The run's health check: watchdog periods and refused inputs against their limits."""

from __future__ import annotations

from pathlib import Path

from delay_tools.analysis.loop_health import loop_health
from delay_tools.bags.signals import DiagnosticStatusRecord, RunSignals


def signals(*statuses: tuple[str, dict[str, str]]) -> RunSignals:
    records = [DiagnosticStatusRecord('/diagnostics', k, k, 0, name, 'running', '', values)
               for k, (name, values) in enumerate(statuses)]
    return RunSignals(Path('bag'), {}, {}, diagnostics=records)


def test_a_clean_run_is_healthy() -> None:
    health = loop_health(signals(('plant', {'ticks_published': '1001', 'watchdog_ticks': '0',
                                            'commands_rejected': '0'}),
                                 ('relay', {'rejected': '1'})))  # one forged message: fine
    assert health.ok and health.rejected == {'plant.commands_rejected': 0, 'relay.rejected': 1}


def test_a_run_mostly_on_the_safe_effort_is_not_a_success() -> None:
    health = loop_health(signals(('plant', {'ticks_published': '1001', 'watchdog_ticks': '900',
                                            'watchdog_episodes': '1'})))
    assert not health.ok
    assert health.problems == ('the watchdog held the safe effort for 900 of 1001 periods '
                               '(1 episodes; limit 10%)',)


def test_refused_inputs_above_the_limit_fail_and_counters_take_their_largest_value() -> None:
    health = loop_health(signals(('relay', {'rejected': '40'}), ('relay', {'rejected': '30'}),
                                 ('controller', {'rejected': '5', 'law': 'pd'}),
                                 ('plant', {'ticks_published': '1001'})))
    assert health.rejected == {'relay.rejected': 40, 'controller.rejected': 5}
    assert not health.ok and '45 inputs were refused for 1001 ticks' in health.problems[0]
    assert loop_health(signals(('relay', {'rejected': '40'}),
                               ('plant', {'ticks_published': '1001'})),
                       max_rejected_fraction=0.05).ok
