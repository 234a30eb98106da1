"""ROS-free tests of the plant's protocol core (ticks, deadline, watchdog, silent node, stats)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from delay_plant.errors import CommandError, ModelError, PlantError
from delay_plant.protocol import PlantProtocol, check_mode
from delay_plant.timebase import (
    NS_PER_S,
    ns_from_seconds,
    period_ns_from_rate,
    rate_from_period_ns,
    seconds_from_ns,
)

MS = 1_000_000


def lockstep(**kwargs: object) -> PlantProtocol:
    args: dict = dict(mode='lockstep', period_ns=MS, last_ticks=3, command_timeout=2.0)
    args.update(kwargs)
    return PlantProtocol(**args)


def realtime(**kwargs: object) -> PlantProtocol:
    args: dict = dict(mode='realtime', period_ns=MS, last_ticks=100, watchdog_periods=3,
                      max_command_age_ns=5 * MS)
    args.update(kwargs)
    return PlantProtocol(**args)


def test_the_core_imports_no_ros() -> None:
    code = ('import sys, delay_plant.protocol, delay_plant.timebase; '
            'sys.exit(any(m.split(".")[0] in ("rclpy", "rosidl_runtime_py") for m in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0


def test_bad_mode_and_pairing_are_refused_naming_the_parameter() -> None:
    with pytest.raises(PlantError, match="parameter mode must be 'lockstep' or 'realtime'"):
        check_mode('fast')
    with pytest.raises(PlantError, match='parameter mode'):
        lockstep(mode='fast')
    with pytest.raises(PlantError, match="parameter command_pairing must be 'stamp' or "
                                         "'sequence', got 'next'"):
        lockstep(command_pairing='next')


def test_lockstep_right_tick_advances_until_the_last_tick() -> None:
    p = lockstep()
    for k in range(3):
        p.tick_published(now=10.0 + k)
        assert p.awaiting and p.deadline == 12.0 + k and p.published == k + 1
        assert p.accept(k * MS) is True
        assert not p.awaiting
        p.advance()
        assert p.tick == k + 1 and p.t_ns == (k + 1) * MS
    p.tick_published(now=20.0)
    assert p.done
    assert p.accept(3 * MS) is False  # the last tick's command ends the run
    assert p.tick == 3


def test_lockstep_wrong_tick_is_refused_with_a_clear_reason() -> None:
    p = lockstep(command_topic='/joint_command')
    p.tick_published(now=0.0)
    with pytest.raises(CommandError) as err:  # refused and counted: the run goes on
        p.accept(5 * MS)
    assert str(err.value) == (
        'lockstep: got a /joint_command stamped 5000000 ns while waiting for tick 0 ns '
        '(awaiting=True); a second controller or a replayed command is on this ROS_DOMAIN_ID?')


def test_lockstep_command_while_no_tick_is_awaited_is_refused() -> None:
    p = lockstep()
    p.tick_published(now=0.0)
    assert p.accept(0)
    with pytest.raises(CommandError, match=r'awaiting=False'):
        p.accept(0)  # a duplicate of the answered command


def test_sequence_pairing_takes_an_older_stamp_but_not_a_future_one() -> None:
    p = lockstep(command_pairing='sequence', command_topic='/joint_command/delayed')
    p.tick_published(now=0.0)
    p.accept(0)
    p.advance()
    p.tick_published(now=0.0)
    assert p.accept(0)  # stamped before tick 1: fine behind a command relay
    p.advance()
    p.tick_published(now=0.0)
    with pytest.raises(CommandError, match='/joint_command/delayed stamped 3000000 ns while '
                                            'waiting for tick 2000000 ns'):
        p.accept(3 * MS)


def test_deadline_is_checked_against_the_monotonic_time_passed_in() -> None:
    p = lockstep(command_timeout=2.0)
    assert p.deadline_missed(1e9) is None  # nothing published, nothing awaited
    p.tick_published(now=100.0)
    assert p.deadline_missed(101.0) is None
    assert p.deadline_missed(102.0) is None  # exactly at the deadline is still in time
    assert p.deadline_missed(102.5) is None  # late, but the relay has not reported since
    late = p.deadline_missed(105.5)  # the grace for a fresh relay report is over
    assert late is not None and late.startswith(
        'lockstep: no /joint_command for tick 0 (t = 0.000000 s) within 2.0 s: ')
    assert late.endswith(' is silent')
    p.accept(0)
    assert p.deadline_missed(1e9) is None  # answered


def test_timeout_names_the_relay_when_it_released_nothing() -> None:
    p = lockstep()
    p.tick_published(now=0.0)
    late = p.deadline_missed(10.0)
    assert late is not None and 'the relay (no samples released' in late
    assert p.silent_node() == ('the relay (no samples released on /joint_states/delayed for 1 '
                               'ticks, by its diagnostics)')


def test_timeout_names_the_relay_when_it_is_behind_the_tick() -> None:
    p = lockstep(last_ticks=10)
    for k in range(4):
        p.tick_published(now=0.0)
        p.accept(k * MS)
        p.advance()
    p.tick_published(now=0.0)
    p.relay_reported(4)  # released ticks 0..3, not tick 4
    assert p.silent_node() == ('the relay (4 samples released on /joint_states/delayed for 5 '
                               'ticks, by its diagnostics)')


def test_timeout_names_the_controller_when_the_relay_released_the_tick() -> None:
    p = lockstep()
    p.tick_published(now=0.0)
    p.relay_reported(1)
    late = p.deadline_missed(10.0)
    assert late == ('lockstep: no /joint_command for tick 0 (t = 0.000000 s) within 2.0 s: the '
                    'controller (tick 0 was released on /joint_states/delayed, no /joint_command '
                    'came back) is silent')


def test_a_stale_relay_report_does_not_blame_the_relay_for_a_dead_controller() -> None:
    """The race of issue 12: the controller dies at tick 5; the relay's last 1 Hz report (heard
    before the tick went out) still says 5 released. The plant waits for a report newer than
    the tick instead of blaming the relay, and names the controller once it comes."""
    p = lockstep(last_ticks=10, command_timeout=2.0)
    for k in range(5):
        p.tick_published(now=100.0)
        p.accept(k * MS)
        p.advance()
    p.relay_reported(5, now=99.9)  # heard before tick 5 went out: says nothing about tick 5
    p.tick_published(now=100.0)
    assert p.deadline_missed(102.5) is None  # late; the relay's word on tick 5 is not in yet
    p.relay_reported(5, now=100.4)  # still too soon after the tick to count against the relay
    assert p.deadline_missed(103.0) is None
    p.relay_reported(6, now=103.1)  # the loaded relay's late report: tick 5 was released
    late = p.deadline_missed(103.2)
    assert late is not None and 'the controller (tick 5 was released' in late


@pytest.mark.parametrize(('heard', 'now', 'blamed'), [
    (101.2, 102.5, True),   # a report a period after the tick still says 5: the relay is behind
    (99.0, 104.9, False),   # only an old report, within the grace: wait
    (99.0, 105.1, True),    # the grace is over and the relay never reported again: the relay
    (None, 105.1, True),    # never heard at all
])
def test_the_relay_is_blamed_on_a_fresh_report_or_when_the_grace_ends(
        heard: float | None, now: float, blamed: bool) -> None:
    p = lockstep(last_ticks=10, command_timeout=2.0)
    for k in range(5):
        p.tick_published(now=100.0)
        p.accept(k * MS)
        p.advance()
    p.tick_published(now=100.0)
    if heard is not None:
        p.relay_reported(5, now=heard)
    late = p.deadline_missed(now)
    assert (late is not None) == blamed
    if blamed:
        assert late is not None and 'the relay (' in late


def test_timeout_behind_a_command_relay_names_both_candidates() -> None:
    p = lockstep(command_topic='/joint_command/delayed')
    p.relay_reported(1)
    assert p.silent_node() == ('the controller or the command relay (tick 0 was released to the '
                               'controller, no command came back on /joint_command/delayed)')


def test_realtime_stamp_in_the_future_or_too_old_is_refused() -> None:
    p = realtime()
    p.tick = 10
    p.check_command_stamp(10 * MS)
    p.check_command_stamp(5 * MS)  # exactly max_command_age old
    with pytest.raises(CommandError) as err:
        p.check_command_stamp(11 * MS)
    assert str(err.value) == ('/joint_command stamp 0.011000 s is in the future '
                              '(now 0.010000 s)')
    with pytest.raises(CommandError) as err:
        p.check_command_stamp(4 * MS)
    assert str(err.value) == ('/joint_command stamp 0.004000 s is older than max_command_age '
                              '(0.005 s)')


def run_periods(p: PlantProtocol, count: int, *, command_every: int = 0,
                start: float = 0.0) -> list[tuple[bool, str | None, str | None]]:
    """Drive ``count`` realtime periods; a command arrives every ``command_every`` periods."""
    log = []
    for i in range(count):
        safe, took_over = p.period_started(start + i * 1e-3, 'gravity')
        back = p.command_received() if command_every and i % command_every == 0 else None
        p.tick_published(now=start + i * 1e-3)
        assert p.period_ended()
        log.append((safe, took_over, back))
    return log


def test_realtime_watchdog_enters_safe_effort_after_n_periods_and_leaves_on_a_command() -> None:
    p = realtime(watchdog_periods=3)
    log = run_periods(p, 4)  # ticks 0..3: 3 - 0 = 3 periods is not yet more than 3
    assert all(not safe for safe, _, _ in log)
    safe, took_over = p.period_started(0.004, 'gravity')  # tick 4
    assert safe and took_over == ('watchdog: no valid command for 3 periods at t = 0.004 s; '
                                  'applying gravity effort')
    assert p.watchdog_active and p.watchdog_episodes == 1 and p.watchdog_ticks == 1
    p.period_ended()
    safe, took_over = p.period_started(0.005, 'gravity')  # still safe, warned only once
    assert safe and took_over is None and p.watchdog_ticks == 2
    back = p.command_received()
    assert back == 'watchdog: valid commands again at t = 0.005 s'
    assert not p.watchdog_active and p.last_command_tick == 5
    assert p.command_received() is None  # no episode to end
    p.period_ended()
    safe, took_over = p.period_started(0.006, 'gravity')
    assert not safe and took_over is None and p.watchdog_episodes == 1


def test_realtime_commands_in_time_keep_the_watchdog_off() -> None:
    p = realtime(watchdog_periods=3)
    log = run_periods(p, 30, command_every=2)
    assert not any(safe or took_over for safe, took_over, _ in log)
    assert p.watchdog_episodes == 0 and p.watchdog_ticks == 0


def test_realtime_run_ends_after_the_last_tick() -> None:
    p = realtime(last_ticks=2)
    ended = []
    for i in range(3):
        p.period_started(float(i), 'zero')
        p.tick_published(now=float(i))
        ended.append(p.period_ended())
        assert not p.awaiting
    assert ended == [True, True, False] and p.tick == 2 and p.published == 3


def test_period_statistics() -> None:
    p = realtime(period_ns=MS)
    assert p.period_statistics() == {}
    for t in (0.0, 0.001, 0.0025):
        p.step_wall.append(t)
    stats = p.period_statistics()
    assert list(stats) == ['achieved_rate_hz', 'period_p50_us', 'period_p95_us', 'period_p99_us',
                           'period_max_us', 'jitter_p99_us', 'deadline_misses', 'periods_on_time']
    assert stats['achieved_rate_hz'] == pytest.approx(1e6 / 1250.0)
    assert stats['period_p50_us'] == pytest.approx(1250.0)
    assert stats['period_max_us'] == pytest.approx(1500.0)
    assert stats['jitter_p99_us'] == pytest.approx(495.0)
    assert stats['deadline_misses'] == 0.0  # the last step is 0.5 ms late: within its period
    assert stats['periods_on_time'] == 1.0  # 1000 and 1500 us: both within half a period


def test_catch_up_periods_do_not_count_towards_the_watchdog() -> None:
    p = realtime(period_ns=MS, watchdog_periods=3)
    p.command_received()
    for i in range(10):  # one late timer call stepping 10 periods back to back
        safe, took_over = p.period_started(0.01, 'zero', catch_up=i > 0)
        assert not safe and took_over is None
        p.tick_published(now=0.01)
        p.period_ended()
    for i in range(3):  # then on-time periods without a command: the watchdog counts these
        assert p.period_started(0.011 + i * 1e-3, 'zero') == (False, None)
        p.tick_published(now=0.011)
        p.period_ended()
    safe, took_over = p.period_started(0.014, 'zero')
    assert safe and took_over is not None and p.watchdog_episodes == 1


def test_deadline_misses_and_periods_on_time() -> None:
    p = realtime(period_ns=MS)
    # scheduled 0, 1, 2, 3, 4 ms; the step of tick 2 starts 1.6 ms late, tick 3 catches up
    # 0.1 ms after it (late by 0.7 ms), tick 4 is on schedule.
    p.step_wall.extend([0.0, 0.001, 0.0036, 0.0037, 0.004])
    stats = p.period_statistics()
    assert stats['deadline_misses'] == 1.0
    assert stats['periods_on_time'] == pytest.approx(1 / 4)  # only 0 -> 1 ms is within 0.5 ms
    assert stats['achieved_rate_hz'] == pytest.approx(1000.0)


def test_status_values_and_summary() -> None:
    p = lockstep()
    p.tick_published(now=0.0)
    p.accept(0)
    p.advance()
    p.tick_published(now=0.0)
    p.rejected = 2
    assert p.status_values(0.5) == {
        'ticks_published': '2', 'periods_integrated': '1', 'commands_rejected': '2',
        'stamps_rejected': '0', 'wall_seconds': '0.500000', 'sim_seconds': '0.001000000', 'mode': 'lockstep',
        'watchdog_episodes': '0', 'watchdog_ticks': '0'}
    assert p.summary(0.5) == ['finished: 2 ticks, 1 periods in 0.500 s wall (4.0 steps/s, '
                              'real-time factor 0.00), 2 commands rejected']
    r = realtime()
    for t in (0.0, 0.001, 0.002):
        r.step_wall.append(t)
    lines = r.summary(1.0)
    assert len(lines) == 2 and lines[1].startswith('realtime: achieved_rate_hz 1000.0, ')
    assert lines[1].endswith('; watchdog episodes 0 (0 periods)')
    assert 'achieved_rate_hz' in r.status_values(1.0)


def test_timebase() -> None:
    assert NS_PER_S == 10**9
    assert seconds_from_ns(1_500_000_000) == 1_500_000_000 * 1e-9
    assert ns_from_seconds(0.3) == 300_000_000 and ns_from_seconds(1e-9) == 1
    assert period_ns_from_rate(1000.0) == MS and rate_from_period_ns(MS) == 1000.0
    with pytest.raises(ModelError, match='rate_hz must be a finite number > 0'):
        period_ns_from_rate(float('nan'))
    with pytest.raises(ModelError, match='not a whole number'):
        period_ns_from_rate(3.0)


def test_commands_stamped_beyond_max_stamp_lead_are_refused_and_counted() -> None:
    for mode in ('lockstep', 'realtime'):
        p = PlantProtocol(mode=mode, period_ns=MS, last_ticks=100, max_stamp_lead_ns=5 * MS)
        p.tick = 10
        p.check_stamp_lead(15 * MS)  # exactly max_stamp_lead ahead: within the window
        for stamp in (15 * MS + 1, (2**31 - 1) * 10**9, -1):
            with pytest.raises(CommandError, match='refused as forged'):
                p.check_stamp_lead(stamp)
        assert p.stamps_rejected == 3
        assert p.status_values(1.0)['stamps_rejected'] == '3'


def test_deadline_text_counts_the_refused_commands() -> None:
    p = lockstep(command_timeout=1.0)
    p.tick_published(now=0.0)
    p.rejected = 2
    assert p.deadline_missed(5.0).endswith('is silent (2 commands refused so far)')
    # a law whose every command is absurd (K = 1e308) is reported as such, not only "silent"
    p.refused('/joint_command effort [1e+308, 0.0] exceeds max_abs_command 1e+06')
    assert p.rejected == 3
    assert p.deadline_missed(5.0).endswith(
        '(3 commands refused so far; the last: /joint_command effort [1e+308, 0.0] exceeds '
        'max_abs_command 1e+06)')
