"""The sweep on a real Dask cluster (distributed.LocalCluster: two worker processes over TCP on
127.0.0.1) gives the local table, also when a worker is killed mid-sweep."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from delay_tools.loop.scenario import default_scenario
from delay_tools.sweep.engine import read_points, run_sweep
from delay_tools.sweep.grid import parse_axis

distributed = pytest.importorskip('distributed')
pytest.importorskip('pyarrow')

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

COLUMNS = ('key', 'index', 'point', 'seed', 'engine', 'stable', 'verdict', 'rms_error',
           'max_error', 'final_max_error', 'effort_peak', 'command_peak')


def _table(path):
    return [{c: r[c] for c in COLUMNS} for r in read_points(path / 'points.parquet')]


@pytest.fixture(scope='module')
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', protocol='tcp', dashboard_address=None,
                                  silence_logs=40) as c:
        yield c


def test_dask_table_equals_local_and_survives_a_killed_worker(cluster, tmp_path) -> None:
    base = default_scenario().replace(duration=1.0)
    axes = [parse_axis('delay=0.02:0.20:0.02'), parse_axis('wn=3,6'),
            parse_axis('controller=computed_torque,pd'),  # pd rows: the single path
            parse_axis('model=arm2dof,motor_joints', zipped=True)]
    base = base.replace(channel={'kind': 'uniform', 'jitter': 0.005})
    local = run_sweep(base, axes, tmp_path / 'local', workers=1, chunk=4, progress=False)
    assert local.summary['row_engines'] == {'batch': 20, 'single': 20}
    remote = run_sweep(base, axes, tmp_path / 'dask', scheduler=cluster.scheduler_address,
                       chunk=4, progress=False)
    assert remote.engine == 'dask'
    assert _table(tmp_path / 'dask') == _table(tmp_path / 'local')

    # kill a worker while the sweep runs: Dask reruns its task, the chunk keys dedupe
    out = tmp_path / 'killed'
    errors: list[BaseException] = []

    def sweep() -> None:
        try:
            run_sweep(base, axes, out, scheduler=cluster.scheduler_address, chunk=2,
                      progress=False)
        except BaseException as exc:  # noqa: BLE001 - reported by the assert below
            errors.append(exc)

    thread = threading.Thread(target=sweep)
    thread.start()
    deadline = time.monotonic() + 120
    while not list((out / 'parts').glob('*.parquet')) and time.monotonic() < deadline:
        time.sleep(0.02)
    nanny = next(iter(cluster.workers.values()))
    pid = nanny.process.process.pid
    os.kill(pid, signal.SIGKILL)  # the worker process this test's cluster started
    parts_at_kill = len(list((out / 'parts').glob('*.parquet')))
    thread.join(300)
    total_parts = len(list((out / 'parts').glob('*.parquet')))
    assert parts_at_kill < total_parts  # the kill came while chunks were still to run
    assert not thread.is_alive() and not errors, errors
    killed = _table(out)
    assert len(killed) == 40 and len({r['key'] for r in killed}) == 40
    assert killed == _table(tmp_path / 'local')
