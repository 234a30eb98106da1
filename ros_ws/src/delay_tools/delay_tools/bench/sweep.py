"""``python -m delay_tools.bench sweep``: scenario-steps/s of the single-scenario simulator, the
batched simulator and the sweep (local processes, a two-worker Dask LocalCluster), on the
delay x wn map of computed torque, and the map's boundary against the exact linear margin."""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from delay_tools.dde.margin import computed_torque_margin
from delay_tools.loop.batch import simulate_batch
from delay_tools.loop.scenario import default_scenario
from delay_tools.loop.simulator import simulate
from delay_tools.sweep.engine import run_sweep
from delay_tools.sweep.grid import apply_point, critically_damped_gains, parse_axis


def _grid(size: int) -> tuple[str, str]:
    d0, d1 = 0.02, 0.40
    w0, w1 = 1.0, 12.0
    return (f'delay={d0}:{d1}:{(d1 - d0) / (size - 1):.12g}',
            f'wn={w0}:{w1}:{(w1 - w0) / (size - 1):.12g}')


def sweep_bench(*, size: int = 40, duration: float = 10.0, repeats: int = 1,
                dask: bool = True) -> dict[str, Any]:
    """Measure (medians over ``repeats``) and return the table as a dict."""
    base = default_scenario().replace(duration=duration)
    delay_text, wn_text = _grid(size)
    axes = [parse_axis(delay_text), parse_axis(wn_text)]
    out: dict[str, Any] = {'grid': f'{size} x {size} (delay x wn)', 'duration_s': duration,
                           'scenario_steps': size * size * (base.ticks + 1)}
    one = base.replace(duration=min(duration, 2.0))
    times, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        simulate(one)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    out['single_steps_per_s'] = (one.ticks + 1) / statistics.median(times)
    out['single_steps_per_cpu_s'] = (one.ticks + 1) / statistics.median(cpu)
    scenarios = [apply_point(one, {'delay': 0.02 + 0.38 * i / (size * size),
                                   'wn': 1.0 + 11.0 * (i % size) / size})
                 for i in range(size * size)]
    times, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        simulate_batch(scenarios, record=False)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    steps = len(scenarios) * (one.ticks + 1)
    out['batch_core_steps_per_s'] = steps / statistics.median(times)
    out['batch_core_steps_per_cpu_s'] = steps / statistics.median(cpu)
    t, c = time.perf_counter(), time.process_time()
    simulate_batch(scenarios, record=True)
    out['batch_recorded_steps_per_s'] = steps / (time.perf_counter() - t)
    out['batch_recorded_steps_per_cpu_s'] = steps / (time.process_time() - c)
    out['load_average'] = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        runs = []
        for r in range(repeats):
            runs.append(run_sweep(base, axes, Path(tmp) / f'local{r}', progress=False))
        local = runs[-1]
        out['sweep_local_seconds'] = statistics.median(o.seconds for o in runs)
        out['sweep_local_engine'] = local.engine
        out['sweep_local_steps_per_s'] = out['scenario_steps'] / out['sweep_local_seconds']
        if dask:
            from distributed import LocalCluster
            with LocalCluster(n_workers=2, threads_per_worker=1, host='127.0.0.1',
                              protocol='tcp', dashboard_address=None, silence_logs=40) as c:
                druns = [run_sweep(base, axes, Path(tmp) / f'dask{r}', progress=False,
                                   scheduler=c.scheduler_address) for r in range(repeats)]
            out['sweep_dask_seconds'] = statistics.median(o.seconds for o in druns)
            out['sweep_dask_steps_per_s'] = out['scenario_steps'] / out['sweep_dask_seconds']
            out['dask_over_local'] = out['sweep_dask_seconds'] / out['sweep_local_seconds']
            out['dask_table_equals_local'] = [
                {k: v for k, v in r.items() if k != 'scenario'} for r in druns[-1].rows] == \
                [{k: v for k, v in r.items() if k != 'scenario'} for r in local.rows]
    step = axes[0].values[1] - axes[0].values[0]
    worst = 0.0
    within = 0
    rows = []
    for line in local.summary['boundary']:
        wn = float(line['params']['wn'])
        exact = computed_torque_margin(*critically_damped_gains(wn))
        found = line['max_stable_delay']
        top, low = max(axes[0].values), min(axes[0].values)
        # agreement: |found - exact| <= one step; a margin beyond the grid's largest delay
        # agrees when every grid delay is stable, one below its smallest when none is
        if exact > top:
            gap = 0.0 if found == top else abs((found or 0.0) - top)
        elif exact < low:
            gap = 0.0 if found is None else abs(found - exact)
        else:
            gap = abs((found if found is not None else low - step) - exact)
        worst = max(worst, gap)
        within += gap <= step + 1e-12
        rows.append({'wn': wn, 'max_stable_delay': found, 'exact_margin': exact,
                     'gap': gap})
    out.update(delay_step=step, boundary_within_one_step=f'{within}/{len(rows)}',
               boundary_worst_gap_s=worst, boundary=rows)
    return out


def sweep_bench_main(args: Any) -> int:
    """Print the table (or ``--json``)."""
    size = getattr(args, 'size', None) or 40
    duration = getattr(args, 'duration', None) or 10.0
    result = sweep_bench(size=size, duration=duration, repeats=args.repeats if args.repeats
                         else 1, dask=not getattr(args, 'no_dask', False))
    if args.json:
        print(json.dumps(result, sort_keys=True))
        return 0
    for key in ('grid', 'scenario_steps', 'load_average', 'single_steps_per_s',
                'single_steps_per_cpu_s', 'batch_core_steps_per_s', 'batch_core_steps_per_cpu_s',
                'batch_recorded_steps_per_s', 'batch_recorded_steps_per_cpu_s',
                'sweep_local_engine', 'sweep_local_seconds', 'sweep_local_steps_per_s',
                'sweep_dask_seconds', 'sweep_dask_steps_per_s', 'dask_over_local',
                'dask_table_equals_local', 'delay_step', 'boundary_within_one_step',
                'boundary_worst_gap_s'):
        if key in result:
            value = result[key]
            print(f'{key:28s} {value:.4g}' if isinstance(value, float) else
                  f'{key:28s} {value}')
    return 0

