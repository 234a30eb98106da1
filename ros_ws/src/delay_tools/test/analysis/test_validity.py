"""Issue 12, class 6: the analysis never calls a run it cannot judge ``stable``.

Table-driven: a healthy recorded run (stable) is spoiled one way at a time -- the recorder's
count check missing or failed, the plant not finished, the run cut short, duplicate joint names,
wrong-length arrays, stamps far outside the run, on each loop topic -- and the verdict must be
``invalid``/``incomplete`` with a reason naming the fault, while the malformed samples are left
out of the metrics instead of being read as a blow-up or as missing ticks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest

from delay_tools.analysis.analyze import analyze_bag
from delay_tools.bags.cdr import clock_cdr, diagnostic_array_cdr, joint_state_cdr
from delay_tools.bags.writer import MANIFEST_NAME, BagWriter

JS = 'sensor_msgs/msg/JointState'
NAMES = ['joint1', 'joint2']
DT = 1_000_000  # ns
RATE = 1000.0


@dataclass
class Run:
    """What the synthetic recorded run contains (a lockstep run of ``ticks`` ticks)."""

    ticks: int = 2001
    scenario_ticks: int = 2001
    manifest: bool = True
    check: dict[str, Any] | None = field(default_factory=lambda: {'ok': True, 'problems': []})
    plant_status: str = 'finished'
    #: (topic, tick, names, position, velocity, effort, stamp_ns): extra messages to add.
    extra: list[tuple[str, int, list[str], list[float], list[float], list[float], int]] = \
        field(default_factory=list)
    names: dict[str, list[str]] = field(default_factory=dict)


def write(path: Path, run: Run) -> Path:
    with BagWriter(path) as bag:
        for topic, msgtype in (('/clock', 'rosgraph_msgs/msg/Clock'), ('/joint_states', JS),
                               ('/reference', JS), ('/joint_command', JS),
                               ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')):
            bag.add_topic(topic, msgtype)
        if run.manifest:
            manifest = {'scenario': {'duration': (run.scenario_ticks - 1) / RATE,
                                     'rate_hz': RATE, 'effort_limit': [50.0, 50.0]},
                        'recorded_by': 'delay_tools.recorder_node', 'ros_domain_id': '7'}
            bag.add_metadata(MANIFEST_NAME, {k: json.dumps(v) for k, v in manifest.items()})
        if run.check is not None:
            bag.add_metadata('delay_loop_check', {k: json.dumps(v)
                                                  for k, v in run.check.items()})
        for k in range(run.ticks):
            t = k * DT
            e = 0.1 * np.exp(-k / 300.0)  # a decaying, i.e. stable, error
            q = [0.5 + e, -0.2 + e]
            bag.write('/clock', clock_cdr(t), t + 10)
            bag.write('/joint_states', joint_state_cdr(t, run.names.get('/joint_states', NAMES),
                                                       q, [0.0, 0.0], [1.0, 1.0]), t + 11)
            bag.write('/reference', joint_state_cdr(t, run.names.get('/reference', NAMES),
                                                    [0.5, -0.2], [0.0, 0.0], [0.0, 0.0]), t + 12)
            bag.write('/joint_command', joint_state_cdr(
                t, run.names.get('/joint_command', NAMES), [], [], [1.0, 1.0]), t + 13)
        for topic, tick, names, pos, vel, eff, stamp in run.extra:
            bag.write(topic, joint_state_cdr(stamp, names, pos, vel, eff), tick * DT + 14)
        last = (run.ticks - 1) * DT
        bag.write('/diagnostics', diagnostic_array_cdr(last, [(0, 'plant', run.plant_status, 'sim', {
            'ticks_published': str(run.ticks), 'wall_seconds': '2.0',
            'sim_seconds': f'{last / 1e9:.9f}'})]), last + 20)
    return path


def forged(topic: str, **kw: Any) -> tuple:
    """One extra message on ``topic`` at tick 1000 (stamp, names, arrays overridable)."""
    return (topic, 1000, kw.get('names', NAMES), kw.get('pos', [0.5, -0.2]),
            kw.get('vel', [0.0, 0.0]), kw.get('eff', [1.0, 1.0]), kw.get('stamp', 1000 * DT + 1))


CASES: dict[str, tuple[Callable[[], Run], str, str]] = {
    # name: (run, verdict, a phrase its reason must hold)
    'controller killed (no count check)': (
        lambda: Run(check=None, plant_status='lockstep: no /joint_command for tick 650 ...',
                    ticks=651, scenario_ticks=5001), 'incomplete', 'no count check'),
    'count check failed': (
        lambda: Run(check={'ok': False, 'problems': ['/clock: 10 recorded, 11 published']}),
        'incomplete', '/clock: 10 recorded, 11 published'),
    'plant did not finish': (
        lambda: Run(plant_status='running'), 'incomplete', 'did not report finished'),
    'fewer ticks than the scenario': (
        lambda: Run(ticks=1501, scenario_ticks=2001), 'incomplete', '1501 of the scenario'),
    'a stamp of 2**31 s on /joint_states': (
        lambda: Run(extra=[forged('/joint_states', stamp=(2**31 - 1) * 10**9)]), 'invalid',
        'stamps outside the run'),
    'a stamp 68 years ahead on /reference': (
        lambda: Run(extra=[forged('/reference', stamp=68 * 365 * 86400 * 10**9)]), 'invalid',
        '/reference sample(s) with stamps outside the run'),
    'a stamp far before the run on /joint_command': (
        lambda: Run(extra=[forged('/joint_command', stamp=-(10**15), pos=[], vel=[])]),
        'invalid', '/joint_command sample(s) with stamps outside the run'),
    'wrong-length position on /joint_states': (
        lambda: Run(extra=[forged('/joint_states', pos=[0.5])]), 'invalid',
        'wrong-length arrays'),
    'wrong-length effort on /reference': (
        lambda: Run(extra=[forged('/reference', eff=[0.0, 0.0, 0.0])]), 'invalid',
        '/reference sample(s) with wrong-length arrays'),
    'duplicate joint names on /joint_states': (
        lambda: Run(names={'/joint_states': ['joint1', 'joint1']}), 'invalid',
        'duplicate joint names'),
    'duplicate joint names on /reference': (
        lambda: Run(names={'/reference': ['joint1', 'joint1']}), 'invalid',
        '/reference has duplicate joint names'),
}


def test_the_healthy_run_is_stable(tmp_path: Path) -> None:
    summary = analyze_bag(write(tmp_path / 'ok', Run())).summary
    assert summary['verdict']['verdict'] == 'stable', summary['verdict']
    assert summary['verdict']['validity']['verdict'] is None
    assert summary['loop']['missing_ticks'] == 0


@pytest.mark.parametrize('case', list(CASES))
def test_a_run_it_cannot_judge_is_never_stable(tmp_path: Path, case: str) -> None:
    make, verdict, phrase = CASES[case]
    summary = analyze_bag(write(tmp_path / 'bag', make())).summary
    got = summary['verdict']
    assert got['verdict'] == verdict, got
    assert phrase in got['reason'], got['reason']
    assert 'stability_verdict' in got  # what the samples alone would say, kept for reference


@pytest.mark.parametrize('topic', ['/joint_states', '/reference'])
@pytest.mark.parametrize('stamp', [(2**31 - 1) * 10**9, 68 * 365 * 86400 * 10**9, -(10**15)])
def test_a_forged_stamp_is_left_out_not_read_as_missing_ticks(tmp_path: Path, topic: str,
                                                              stamp: int) -> None:
    summary = analyze_bag(write(tmp_path / 'bag', Run(extra=[forged(topic, stamp=stamp)]))).summary
    loop = summary['loop']
    assert loop['missing_ticks'] == 0
    assert loop['samples'] == 2001
    assert abs(loop['duration'] - 2.0) < 1e-9
    assert summary['verdict']['validity']['rejected'] == {topic: {'stamps outside the run': 1}}
    assert summary['verdict']['stability_verdict'] == 'stable'  # the real samples are fine


@pytest.mark.parametrize('field_name', ['pos', 'vel', 'eff'])
def test_a_wrong_length_array_is_not_a_blow_up(tmp_path: Path, field_name: str) -> None:
    bad = {'pos': [0.5], 'vel': [0.0, 0.0, 0.0], 'eff': [1.0]}[field_name]
    summary = analyze_bag(write(tmp_path / 'bag', Run(
        extra=[forged('/joint_states', **{field_name: bad})]))).summary
    assert summary['verdict']['verdict'] == 'invalid'
    assert 'blow-up' not in summary['verdict']['stability_reason']
    assert summary['verdict']['stability_verdict'] == 'stable'
    assert summary['verdict']['validity']['rejected'] == {
        '/joint_states': {'wrong-length arrays': 1}}


def test_a_bag_of_another_recorder_is_judged_on_its_samples(tmp_path: Path) -> None:
    """No manifest of ours: no count check to expect, so stable/unstable still apply."""
    summary = analyze_bag(write(tmp_path / 'foreign', Run(manifest=False, check=None))).summary
    assert summary['verdict']['verdict'] == 'stable'
