"""Issue 12, class 3: the launcher's shutdown protocol, stops at any moment, a full disk.

Table-driven over run lengths, machine load and the moment a node is stopped. Everything runs
through real processes over real DDS (the launcher's four ``python -m`` nodes).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from delay_tools.bags.reader import topic_counts
from delay_tools.launch.launcher import launch
from delay_tools.loop.scenario import Scenario

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow, pytest.mark.timeout(900)]

TICK_TOPICS = ('/clock', '/joint_states', '/joint_states/delayed', '/joint_command', '/reference')


def _run_short(tmp_path: Path, name: str, duration: float) -> tuple[str, Path]:
    bag = tmp_path / name
    log_path = tmp_path / f'{name}.log'
    with open(log_path, 'w') as log:
        result = launch(Scenario(duration=duration, delay=0.05), bag, log_stream=log)
    log_text = log_path.read_text()
    assert result.ok, (result.failed, result.returncodes, log_text[-3000:])
    assert result.returncodes == {'plant': 0, 'controller': 0, 'relay': 0, 'recorder': 0}
    ticks = round(duration * 1000) + 1
    counts = topic_counts(bag)
    assert {t: counts[t] for t in TICK_TOPICS} == dict.fromkeys(TICK_TOPICS, ticks)
    assert 'Traceback' not in log_text and 'exited early' not in log_text
    return log_text, bag


def test_twenty_very_short_runs_all_succeed(tmp_path: Path) -> None:
    """0.1-0.5 s runs: the recorder closes the bag before the plant's process has exited (the
    plant still waits for its last acknowledgements); that is the protocol's normal end."""
    for k in range(20):
        _run_short(tmp_path, f'run{k}', (0.1, 0.2, 0.3, 0.4, 0.5)[k % 5])


@pytest.fixture
def busy_cores():
    """One busy process per core beside the test (killed by PID afterwards)."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
             for _ in range(os.cpu_count() or 2)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
            proc.wait(10)


@pytest.mark.parametrize('duration', [0.1, 0.3, 0.5])
def test_the_stop_race_under_cpu_load(tmp_path: Path, busy_cores: list, duration: float) -> None:
    assert all(p.poll() is None for p in busy_cores)
    _run_short(tmp_path, 'loaded', duration)
    assert all(p.poll() is None for p in busy_cores)  # the load was there all along


# --------------------------------------------------------------------- stopped at any moment

@pytest.mark.parametrize(('signum', 'after'), [
    (signal.SIGTERM, 0.0), (signal.SIGTERM, 0.05), (signal.SIGTERM, 0.3), (signal.SIGTERM, 1.0),
    (signal.SIGTERM, 2.5), (signal.SIGINT, 1.5), (signal.SIGINT, 3.0),
])
def test_the_plant_stopped_at_any_moment_prints_no_traceback(tmp_path: Path, signum: int,
                                                             after: float) -> None:
    """Start-up (importing, waiting for endpoints) or mid-run (realtime, nobody listening):
    a clean exit code and no Python traceback (no KeyboardInterrupt, no RCLError)."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(int(env.get('ROS_DOMAIN_ID', '100')) + 5)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'delay_plant.plant_node', '--ros-args', '-p', 'mode:=realtime',
         '-p', 'duration:=0.3', '-p', 'min_state_subscribers:=0', '-p',
         'min_clock_subscribers:=0'], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    time.sleep(after)
    proc.send_signal(signum)
    out, _ = proc.communicate(timeout=60)
    assert 'Traceback' not in out, out
    assert proc.returncode in (0, 1, 130, -signal.SIGTERM), (proc.returncode, out)


# --------------------------------------------------------------------------------- full disk

@pytest.fixture
def small_disk(tmp_path: Path):
    """A 1 MiB tmpfs (needs mount rights: skipped with the reason otherwise).

    Large enough for a few complete 1 MiB (uncompressed) chunks before it fills, whatever the
    machine's speed: a 192 kB one could fill inside the first chunk, leaving nothing to recover.
    """
    mnt = tmp_path / 'small_disk'
    mnt.mkdir()
    result = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=1m', 'tmpfs', str(mnt)],
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        pytest.skip(f'cannot mount a small tmpfs here: {result.stderr.strip() or "no rights"}')
    try:
        yield mnt
    finally:
        subprocess.run(['umount', '-l', str(mnt)], check=False)


def test_a_full_disk_is_one_clear_error_and_the_bag_can_be_recovered(tmp_path: Path,
                                                                     small_disk: Path) -> None:
    from delay_tools.bags.recover import recover
    bag = small_disk / 'run'
    log_path = tmp_path / 'run.log'
    with open(log_path, 'w') as log:
        result = launch(Scenario(duration=30.0, delay=0.05), bag, log_stream=log)
    log_text = log_path.read_text()
    assert not result.ok
    assert result.returncodes['recorder'] == 1, (result.returncodes, log_text[-3000:])
    assert 'Traceback' not in log_text, log_text[-3000:]
    assert log_text.count('the disk is full') == 1, log_text[-3000:]
    assert f'python -m delay_tools recover {bag}' in log_text
    saved = recover(bag, tmp_path / 'saved')
    assert saved.total > 0 and saved.messages.get('/clock', 0) > 0
    assert not saved.complete  # the file ends where the disk did
