"""``run`` ends with a health check of the bag it wrote: a run mostly on the watchdog's safe
effort, or with many refused inputs, exits 1 even when every message was recorded."""

from __future__ import annotations

import argparse

from rosbags.typesys import Stores, get_typestore

from delay_tools.bags.writer import BagWriter
from delay_tools.cli.run import _health_check

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
DIAG = 'diagnostic_msgs/msg/DiagnosticArray'


def diag_cdr(name: str, values: dict[str, str]) -> bytes:
    kv = T['diagnostic_msgs/msg/KeyValue']
    msg = T[DIAG](header=T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id=''),
        status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=0, name=name, message='finished', hardware_id='',
            values=[kv(key=k, value=v) for k, v in values.items()])])
    return bytes(TS.serialize_cdr(msg, DIAG))


def bag_with(tmp_path, *statuses: tuple[str, dict[str, str]]):
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic('/diagnostics', DIAG)
        for k, (name, values) in enumerate(statuses):
            bag.write('/diagnostics', diag_cdr(name, values), 1_000 + k)
    return path


ARGS = argparse.Namespace(max_watchdog_fraction=0.1, max_rejected_fraction=0.01)


def test_a_run_held_by_the_watchdog_fails_the_check(tmp_path) -> None:
    bag = bag_with(tmp_path, ('relay', {'rejected': '1', 'stamp_rejected': '1'}),
                   ('plant', {'ticks_published': '1001', 'watchdog_episodes': '1',
                              'watchdog_ticks': '950', 'commands_rejected': '0'}))
    health = _health_check(bag, ARGS)
    assert health['ok'] is False and health['watchdog_ticks'] == 950
    assert 'the watchdog held the safe effort for 950 of 1001 periods' in health['problems'][0]


def test_one_refused_forged_message_keeps_a_run_healthy(tmp_path) -> None:
    bag = bag_with(tmp_path, ('relay', {'rejected': '1', 'stamp_rejected': '1'}),
                   ('plant', {'ticks_published': '1001', 'watchdog_ticks': '0',
                              'commands_rejected': '1'}))
    health = _health_check(bag, ARGS)
    assert health == {'ok': True, 'ticks': 1001, 'watchdog_episodes': 0, 'watchdog_ticks': 0,
                      'rejected': {'plant.commands_rejected': 1, 'relay.rejected': 1},
                      'problems': []}
