"""Faults through real processes: a controller killed mid-run; two runs side by side."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from delay_tools.launch.launcher import NODE_MODULES, child_environment
from delay_tools.launch.parameters import node_parameters, write_params_file
from delay_tools.loop.scenario import Scenario

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow, pytest.mark.timeout(400)]


def start(name: str, params_file: Path, env: dict, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', NODE_MODULES[name], '--ros-args',
                             '--params-file', str(params_file)], env=env,
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT)


def test_controller_killed_mid_run_stops_the_plant_and_keeps_the_bag(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    scenario = Scenario(duration=600.0, delay=0.1)  # far longer than the test: killed midway
    bag = tmp_path / 'killed_controller'
    params = node_parameters(scenario, bag)
    params['plant']['command_timeout'] = 2.0
    params['controller']['min_command_subscribers'] = 2
    params_file = write_params_file(params, tmp_path / 'params.yaml')
    env = child_environment()
    env['ROS_DOMAIN_ID'] = str(int(os.environ.get('ROS_DOMAIN_ID', '100')) + 3)
    procs = {name: start(name, params_file, env, tmp_path / f'{name}.log')
             for name in ('recorder', 'relay', 'controller', 'plant')}
    try:
        end = time.monotonic() + 60
        while 'graph matched' not in (tmp_path / 'plant.log').read_text():
            assert time.monotonic() < end, (tmp_path / 'plant.log').read_text()
            time.sleep(0.1)
        time.sleep(1.5)
        procs['controller'].send_signal(signal.SIGKILL)
        assert procs['plant'].wait(30) == 1
        assert procs['recorder'].wait(30) == 1   # bag closed; the count check flags the error
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
    plant_log = (tmp_path / 'plant.log').read_text()
    assert 'no /joint_command for tick' in plant_log
    line = plant_log.split('no /joint_command for tick')[1].splitlines()[0]
    assert 'the controller (tick' in line and 'no /joint_command came back' in line
    assert (bag / 'metadata.yaml').is_file()
    counts: dict[str, int] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, _ in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        diag = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                reader.messages(connections=[c for c in reader.connections
                                             if c.topic == '/diagnostics'])]
    errors = [s for d in diag for s in d.status if s.name == 'plant' and s.level == 2]
    assert errors, 'the plant error is in the bag'
    published = int({kv.key: kv.value for kv in errors[-1].values}['ticks_published'])
    assert published > 100
    # Nothing recorded before the fault is lost: every tick the plant published is in the bag,
    # and every tick but the last one (unanswered) has its command.
    assert counts['/joint_states'] == counts['/clock'] == published
    assert counts['/joint_states/delayed'] == published
    # and every tick but the last one (unanswered) has its command - except that the command
    # in flight when the controller died may have reached the plant but not the recorder (the
    # dead writer cannot retransmit): at most that one message is missing.
    assert published - 2 <= counts['/joint_command'] <= published - 1
    assert published - 2 <= counts['/reference'] <= published


def test_two_runs_at_once_pick_distinct_domains_and_never_see_each_other(tmp_path: Path) -> None:
    """Two launchers started without ROS_DOMAIN_ID reserve different domains (flock) and run
    localhost-only; each bag has exactly its own ticks (cross-talk would double the counts or
    break the lockstep)."""
    runs = []
    for k in (1, 2):
        env = {key: value for key, value in os.environ.items() if key != 'ROS_DOMAIN_ID'}
        env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)  # the default must be localhost anyway
        bag = tmp_path / f'run{k}'
        log = open(tmp_path / f'run{k}.log', 'w')
        runs.append((bag, log, subprocess.Popen(
            [sys.executable, '-m', 'delay_tools', 'run', '--duration', '3', '--delay',
             str(0.05 * k), '--out', str(bag), '--json', '--no-analysis'], env=env,
            stdout=subprocess.PIPE, stderr=log, text=True)))
    domains = []
    for k, (bag, log, proc) in enumerate(runs, start=1):
        out, _ = proc.communicate(timeout=300)
        log.close()
        assert proc.returncode == 0, (tmp_path / f'run{k}.log').read_text()[-2000:]
        summary = json.loads(out)
        for topic in ('/clock', '/joint_states', '/joint_states/delayed', '/joint_command',
                      '/reference'):
            assert summary['counts'][topic] == 3001, (k, topic)
        from delay_tools.bags.signals import load_signals
        signals = load_signals(bag)
        manifest = signals.manifest()
        domains.append(int(manifest['ros_domain_id']))
        assert manifest['ros_automatic_discovery_range'] == 'LOCALHOST'
        series = signals.series
        lag = series['/joint_states'].stamp_ns - series['/joint_states/delayed'].stamp_ns
        assert lag[-1] == int(0.05 * k * 1e9)
        assert np.all(np.diff(series['/joint_states'].stamp_ns) == 1_000_000)
    assert domains[0] != domains[1]
    assert str(os.environ['ROS_DOMAIN_ID']) not in map(str, domains)  # not the test session's


def test_realtime_relay_restart_watchdog_takes_over_and_the_run_continues(tmp_path: Path) -> None:
    scenario = Scenario(duration=8.0, delay=0.05, rate_hz=200.0)
    params = node_parameters(scenario, tmp_path / 'unused', mode='realtime', record=False)
    params['plant']['watchdog_periods'] = 20
    params['plant']['safe_effort'] = 'gravity'
    params_file = write_params_file(params, tmp_path / 'params.yaml')
    env = child_environment()
    env['ROS_DOMAIN_ID'] = str(int(os.environ.get('ROS_DOMAIN_ID', '100')) + 5)
    procs = {name: start(name, params_file, env, tmp_path / f'{name}.log')
             for name in ('relay', 'controller', 'plant')}
    second = None
    try:
        end = time.monotonic() + 60
        while 'graph matched' not in (tmp_path / 'plant.log').read_text():
            assert time.monotonic() < end, (tmp_path / 'plant.log').read_text()[-2000:]
            assert procs['plant'].poll() is None, (tmp_path / 'plant.log').read_text()[-2000:]
            time.sleep(0.1)
        time.sleep(1.5)
        procs['relay'].send_signal(signal.SIGTERM)
        assert procs['relay'].wait(10) == 0, (tmp_path / 'relay.log').read_text()[-2000:]
        time.sleep(1.0)
        second = start('relay', params_file, env, tmp_path / 'relay2.log')
        assert procs['plant'].wait(120) == 0, (tmp_path / 'plant.log').read_text()[-3000:]
    finally:
        for proc in [*procs.values(), second]:
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
    log = (tmp_path / 'plant.log').read_text()
    assert 'watchdog: no valid command for 20 periods' in log
    assert 'applying gravity effort' in log
    back = log.index('watchdog: valid commands again')
    assert back > log.index('watchdog: no valid command')
    assert 'finished: 1601 ticks' in log
    # the pacing thread's scheduling: granted, or a warning that says why not (which one
    # depends on the machine's permissions; that the outcome is said either way is the check)
    assert 'realtime: SCHED_FIFO 50' in log or 'SCHED_FIFO 50 not granted' in log
    assert 'realtime: cpu_dma_latency 0 us' in log or 'cpu_dma_latency 0 us not granted' in log
