"""``python -m delay_tools bench``: loop speed of the graph against the transport floor.

Measured side by side in one run, interleaved, medians over repeats (steps/s):
  * the lockstep graph (plant + relay + controller) in one process and as three processes, and
    with the recorder (in one process; as four processes: the main job, ``scripts/run.sh``);
  * the floor: the same three hops with the same messages and no computation
    (:mod:`delay_tools.bench.pingpong`), with every executor strategy of
    :mod:`delay_plant.spinning` (``single`` = rclpy's SingleThreadedExecutor, ``events``,
    ``waitset``), in one process and across processes;
  * the ratio of each graph figure to the best floor of its kind (target >= 0.85);
  * the offline simulator.
Each figure is reported with its target (the issue's floor) and the strategy the nodes ran with
(``$DELAY_LOOP_EXECUTOR``, default ``events``).
"""

from __future__ import annotations

import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from delay_tools.loop.scenario import Scenario
from delay_tools.progress import expect, step


def _fresh_context() -> Any:
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    return context


def _spin(executor: Any, future: Any, timeout: float, batch: Any = None) -> None:
    """Spin until ``future`` is done (:func:`delay_tools.recorder_node.spin_taking`)."""
    from delay_tools.recorder_node import spin_taking
    spin_taking(executor, future.done, timeout, batch)


def inprocess_graph(steps: int, *, record: bool = False) -> float:
    """Lockstep steps/s of the graph in one process (the process's executor strategy); with
    ``record`` the recorder is in no executor: its batch take (:class:`BatchTake`) runs every
    ``poll_period`` between the graph's callbacks, as in its own process."""
    import rclpy
    from rclpy.parameter import Parameter

    from delay_controller.controller_node import ControllerNode
    from delay_plant.plant_node import PlantNode
    from delay_plant.spinning import make_executor
    from delay_tools.launch.parameters import node_parameters
    from delay_tools.recorder_node import BatchTake, RecorderNode
    from delay_tools.relay_node import RelayNode
    classes = {'plant': PlantNode, 'relay': RelayNode, 'controller': ControllerNode,
               'recorder': RecorderNode}
    context = _fresh_context()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Scenario(duration=(steps - 1) / 1000.0)
        params = node_parameters(scenario, Path(tmp) / 'bag', record=record)
        nodes = {name: classes[name](context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()]) for name, values in params.items()}
        executor = make_executor(context=context)
        for name, node in nodes.items():
            if name != 'recorder':
                executor.add_node(node)
        # the recorder takes in batches between the graph's callbacks, as its own process does
        batch = BatchTake(nodes['recorder']) if record else None
        try:
            _spin(executor, nodes['plant'].finished, 300.0, batch)
            if record:
                _spin(executor, nodes['recorder'].finished, 60.0, batch)
                nodes['recorder'].close()
            plant = nodes['plant']
            rate = plant.published / plant.wall_seconds
        finally:
            executor.shutdown()
            if batch is not None:
                batch.shutdown()
            for node in nodes.values():
                node.destroy_node()
            rclpy.try_shutdown(context=context)
    return rate


def inprocess_floor(steps: int, strategy: str | None = None) -> float:
    """Lockstep steps/s of the bare three-hop ping-pong in one process (executor ``strategy``)."""
    import rclpy

    from delay_plant.spinning import make_executor
    from delay_tools.bench.pingpong import Forwarder, Responder, Source
    context = _fresh_context()
    source = Source(steps, context=context)
    nodes = [source, Forwarder(context=context), Responder(context=context)]
    executor = make_executor(context=context, strategy=strategy)
    for node in nodes:
        executor.add_node(node)
    try:
        _spin(executor, source.finished, 300.0)
        rate = source.steps_per_second
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return rate


def multiprocess_graph(steps: int, *, record: bool = False, live: bool = False) -> float:
    """Lockstep steps/s of plant, relay, controller as three processes (four with the recorder:
    the paper's default experiment as ``scripts/run.sh --scenario default`` starts it); ``live``:
    the recorder also serves the Foxglove live view (any free port on 127.0.0.1, no client)."""
    from delay_tools.launch.launcher import launch
    with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / 'log', 'w+') as log:
        result = launch(Scenario(duration=(steps - 1) / 1000.0), Path(tmp) / 'bag', record=record,
                        log_stream=log, foxglove=('127.0.0.1', 0) if live else None)
        log.seek(0)
        text = log.read()
    match = re.search(r'finished: (\d+) ticks, \d+ periods in ([0-9.]+) s wall', text)
    if not result.ok or match is None:
        raise RuntimeError(f'multi-process graph failed: {result.returncodes}\n{text[-2000:]}')
    return int(match.group(1)) / float(match.group(2))


def multiprocess_floor(steps: int, strategy: str | None = None, *,
                       taker: bool = False) -> float:
    """Lockstep steps/s of the bare ping-pong as three processes (executor ``strategy``);
    ``taker``: four, with the recorder's floor taking every message in 5 ms batches."""
    from delay_plant.spinning import executor_strategy
    from delay_tools.launch.launcher import child_environment
    env = child_environment()
    base = [sys.executable, '-m', 'delay_tools.bench.pingpong', '--executor',
            executor_strategy(strategy)]
    roles = ('forwarder', 'responder', 'taker') if taker else ('forwarder', 'responder')
    others = [subprocess.Popen(base + ['--role', role], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL) for role in roles]
    try:
        out = subprocess.run(base + ['--role', 'source', '--steps', str(steps),
                                     *(['--with-taker'] if taker else [])], env=env,
                             capture_output=True, text=True, timeout=300, check=True).stdout
    finally:
        for proc in others:
            proc.send_signal(2)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
    match = re.search(r'pingpong steps/s ([0-9.]+)', out)
    if match is None:
        raise RuntimeError(f'ping-pong printed no rate: {out!r}')
    return float(match.group(1))


#: Ticks of the offline case at least: the default scenario's 10 s (``python -m delay_tools
#: sim`` as a user runs it); 3000 ticks take 50 ms, too short to time on a shared machine.
OFFLINE_MIN_STEPS = 10001


def offline(steps: int) -> float:
    """Steps/s of the offline simulator on the default scenario (at least
    :data:`OFFLINE_MIN_STEPS` ticks)."""
    from delay_tools.loop.simulator import simulate
    steps = max(steps, OFFLINE_MIN_STEPS)
    start = time.perf_counter()
    simulate(Scenario(duration=(steps - 1) / 1000.0))
    return steps / (time.perf_counter() - start)


#: The issue's targets: graph figures in steps/s, floors' ratios as fractions.
TARGETS: dict[str, float] = {
    'multiprocess_graph_recorded': 1000.0,
    'multiprocess_graph': 1300.0,
    'inprocess_graph_recorded': 6000.0,
    'offline_simulator': 50000.0,
}
RATIO_TARGET = 0.85
#: Issue 16: the live view with no client connected slows the lockstep loop by <= 5 %.
LIVE_RATIO_TARGET = 0.95


def bench_cases() -> dict[str, Callable[[int], float]]:
    """Every case by name (graph, floors of each strategy, offline)."""
    from delay_plant.spinning import STRATEGIES
    cases: dict[str, Callable[[int], float]] = {
        'inprocess_graph': inprocess_graph,
        'inprocess_graph_recorded': lambda n: inprocess_graph(n, record=True),
        'multiprocess_graph': multiprocess_graph,
        'multiprocess_graph_recorded': lambda n: multiprocess_graph(n, record=True),
        # issue 16: the live view with no client must cost <= 5 % (paired with the case above)
        'multiprocess_graph_live': lambda n: multiprocess_graph(n, record=True, live=True),
    }
    for strategy in STRATEGIES:
        cases[f'inprocess_floor_{strategy}'] = \
            lambda n, s=strategy: inprocess_floor(n, s)  # type: ignore[misc]
        cases[f'multiprocess_floor_{strategy}'] = \
            lambda n, s=strategy: multiprocess_floor(n, s)  # type: ignore[misc]
        # the main job's floor: the same with a fourth process taking every message
        cases[f'multiprocess_floor_recorded_{strategy}'] = \
            lambda n, s=strategy: multiprocess_floor(n, s, taker=True)  # type: ignore[misc]
    cases['offline_simulator'] = offline
    return cases


def bench_main(args: Any) -> int:
    """Run every measurement ``repeats`` times, interleaved; print medians, targets and ratios."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from delay_plant.spinning import STRATEGIES, executor_strategy
    from delay_tools.launch.domains import ensure_domain_id
    ensure_domain_id()
    strategy = executor_strategy()
    cases = bench_cases()
    from delay_tools.bench.realtime import (
        ON_TIME_TARGET,
        RATE_TOLERANCE,
        realtime_cases,
        run_realtime_case,
    )
    realtime_seconds = float(getattr(args, 'realtime_seconds', 0.0) or 0.0)
    try:
        rates = [float(r) for r in str(getattr(args, 'realtime_rates', '') or '').split(',')
                 if r.strip()]
    except ValueError:
        print(f'bench: --realtime-rates {args.realtime_rates!r}: expected comma-separated Hz',
              file=sys.stderr)
        return 2
    if not (math.isfinite(realtime_seconds) and realtime_seconds >= 0) or \
            any(not (math.isfinite(r) and r > 0) for r in rates):
        print('bench: --realtime-seconds must be >= 0 and --realtime-rates > 0 (finite)',
              file=sys.stderr)
        return 2
    rt_cases = realtime_cases(rates, realtime_seconds) if realtime_seconds > 0 else {}
    # Old names: the floor of the strategy the loop runs with.
    aliases = {'inprocess_floor': f'inprocess_floor_{strategy}',
               'multiprocess_floor': f'multiprocess_floor_{strategy}'}
    if getattr(args, 'cases', None):
        wanted = [aliases.get(w, w) for w in args.cases.split(',')]
        unknown = {w for w in wanted if w not in cases and w not in rt_cases
                   and not re.fullmatch(r'realtime_(graph|floor)_[0-9.e+]+hz', w)}
        every_rt = realtime_cases(rates or [1000.0, 2000.0], 60.0)
        if unknown:
            print(f'bench: unknown case(s) {sorted(unknown)}; known: '
                  f'{sorted(cases) + sorted(aliases) + sorted(every_rt)}', file=sys.stderr)
            return 2
        missing = [w for w in wanted if w not in cases and w not in rt_cases]
        if missing:
            print(f'bench: {missing}: a realtime case needs --realtime-seconds > 0 and its rate '
                  f'in --realtime-rates (now {realtime_seconds:g} s at {rates} Hz)',
                  file=sys.stderr)
            return 2
        rt_cases = {name: rt_cases[name] for name in wanted if name in rt_cases}
        cases = {name: cases[name] for name in wanted if name in cases}
    load_start = os.getloadavg()
    samples: dict[str, list[float]] = {name: [] for name in cases}
    expect(args.repeats * len(cases) + len(rt_cases))
    failed: list[str] = []
    for repeat in range(args.repeats):
        for name, case in cases.items():
            try:
                value = case(args.steps)
            except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
                # reported; the other cases and repeats go on (TimeoutError is an OSError)
                failed.append(f'{name} (repeat {repeat + 1})')
                step(f'{name} failed')
                print(f'bench: repeat {repeat + 1}/{args.repeats} {name} failed: {exc}',
                      file=sys.stderr)
                continue
            step(f'{name} {value:.0f} steps/s')
            samples[name].append(value)
            print(f'bench: repeat {repeat + 1}/{args.repeats} {name}: {value:.1f} steps/s',
                  file=sys.stderr)
    samples = {name: values for name, values in samples.items() if values}
    cases = {name: case for name, case in cases.items() if name in samples}
    realtime: dict[str, dict[str, Any]] = {}
    for name, (kind, rate) in rt_cases.items():  # once each: every run is a minute
        try:
            realtime[name] = run_realtime_case(kind, rate, realtime_seconds)
        except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
            # a failed case is reported, and the figures measured so far are not lost
            failed.append(name)
            realtime[name] = {'error': str(exc)[-2000:], 'meets_on_time': False,
                              'meets_rate': False}
            print(f'bench: {name} failed: {exc}', file=sys.stderr)
            continue
        step(f"{name} {100 * realtime[name].get('periods_on_time', 0.0):.2f} % on time")
        print(f"bench: {name}: {100 * realtime[name].get('periods_on_time', 0.0):.3f} % of "
              f'periods on time', file=sys.stderr)
    for name, measured in realtime.items():
        floor_name = name.replace('_graph_', '_floor_')
        if name.startswith('realtime_graph_') and floor_name in realtime:
            floor_on_time = realtime[floor_name].get('periods_on_time')
            measured['floor'] = floor_name
            measured['ratio_on_time_to_floor'] = (
                measured.get('periods_on_time', 0.0) / floor_on_time if floor_on_time else None)
    med = {name: statistics.median(values) for name, values in samples.items()}
    for old, new in aliases.items():
        if new in med:
            med[old] = med[new]

    def best_floor(kind: str, variant: str = '') -> str | None:
        floors = [f'{kind}_floor_{variant}{s}' for s in STRATEGIES
                  if f'{kind}_floor_{variant}{s}' in med]
        return max(floors, key=lambda f: med[f]) if floors else None

    def paired(graph: str, floor: str | None) -> float | None:
        if graph not in samples or floor is None:
            return None
        return statistics.median(g / f for g, f in zip(samples[graph], samples[floor]))

    figures: dict[str, dict[str, Any]] = {}
    for name in cases:
        kind = name.split('_')[0]
        floor = best_floor(kind) if name.endswith(('graph', 'graph_recorded')) else None
        entry: dict[str, Any] = {'median_steps_per_second': med[name], 'samples': samples[name]}
        if name in TARGETS:
            entry['target'] = TARGETS[name]
            entry['meets_target'] = med[name] >= TARGETS[name]
        if floor is not None:
            ratio = paired(name, floor)
            entry.update({'floor': floor, 'floor_steps_per_second': med[floor],
                          'ratio_to_floor': ratio, 'ratio_target': RATIO_TARGET,
                          'meets_ratio_target': ratio is not None and ratio >= RATIO_TARGET})
        recorded_floor = best_floor(kind, 'recorded_') if name.endswith('graph_recorded') \
            else None
        if recorded_floor is not None:  # the floor with a fourth process taking every message
            ratio = paired(name, recorded_floor)
            entry.update({'recorded_floor': recorded_floor,
                          'recorded_floor_steps_per_second': med[recorded_floor],
                          'ratio_to_recorded_floor': ratio,
                          'meets_ratio_to_recorded_floor': ratio is not None and
                          ratio >= RATIO_TARGET})
        figures[name] = entry
    report = {
        'steps': args.steps, 'repeats': args.repeats, 'executor_strategy': strategy,
        'figures': figures,
        'median_steps_per_second': med, 'samples': samples,
        'ratio_inprocess_graph_to_floor': paired('inprocess_graph', best_floor('inprocess')),
        'ratio_multiprocess_graph_to_floor': paired('multiprocess_graph',
                                                    best_floor('multiprocess')),
        'ratio_multiprocess_graph_recorded_to_floor': paired('multiprocess_graph_recorded',
                                                             best_floor('multiprocess')),
        # the live view's cost with no client: paired per repeat with the recorded main job
        'ratio_live_to_recorded': paired('multiprocess_graph_live', 'multiprocess_graph_recorded')
        if 'multiprocess_graph_recorded' in samples else None,
        'live_ratio_target': LIVE_RATIO_TARGET,
        'realtime': realtime, 'realtime_seconds': realtime_seconds, 'failed_cases': failed,
        'cpu_count': os.cpu_count(), 'load_average': os.getloadavg(),
        'load_average_start': load_start,
    }
    if args.json:
        print(json.dumps(report, sort_keys=True))
        return 1 if failed else 0
    print(f'executor strategy: {strategy}')
    print(f"{'case':<38}{'median steps/s':>16}{'target':>9}{'/ best floor':>14}   samples")
    for name, entry in figures.items():
        shown = ', '.join(f'{v:.0f}' for v in entry['samples'])
        target = f"{entry['target']:.0f}" if 'target' in entry else '-'
        ratio = entry.get('ratio_to_floor')
        ratio_text = f'{ratio:.3f}' if ratio is not None else '-'
        recorded = entry.get('ratio_to_recorded_floor')
        extra = f'   ({recorded:.3f} of the 4-process floor)' if recorded is not None else ''
        print(f"{name:<38}{entry['median_steps_per_second']:>16.1f}{target:>9}"
              f"{ratio_text:>14}   {shown}{extra}")
    print(f'ratios: median of paired ratios to the best floor of the same kind (target >= '
          f'{RATIO_TARGET:.2f})')
    if report['ratio_live_to_recorded'] is not None:
        print(f"live view, no client: {report['ratio_live_to_recorded']:.3f} of the recorded "
              f'main job (median of paired ratios; target >= {LIVE_RATIO_TARGET:.2f})')
    if realtime:
        print(f"{'realtime case':<30}{'on time':>10}{'misses':>8}{'rate Hz':>10}"
              f"{'p50/p99/max period us':>24}{'lost':>6}  scheduling")
    for name, entry in realtime.items():
        period = '/'.join(f"{entry.get(k, float('nan')):.0f}"
                          for k in ('period_p50_us', 'period_p99_us', 'period_max_us'))
        lost = entry.get('messages_lost')
        print(f"{name:<30}{100 * entry.get('periods_on_time', 0.0):>9.2f}%"
              f"{entry.get('deadline_misses', 0):>8.0f}{entry.get('achieved_rate_hz', 0):>10.1f}"
              f"{period:>24}{'-' if lost is None else lost:>6}  "
              f"{entry.get('realtime_priority', '-')}; {entry.get('cpu_dma_latency', '-')}")
    if realtime:
        print(f'realtime target: >= {100 * ON_TIME_TARGET:.1f} % of periods within half a '
              f'period, rate within {100 * RATE_TOLERANCE:g} %, nothing lost; the floor is the '
              'same pacing loop with no work')
    print(f'load average: {load_start[0]:.2f} at the start, {os.getloadavg()[0]:.2f} at the end '
          f'on {os.cpu_count()} cores')
    if failed:
        print(f'bench: failed: {failed}', file=sys.stderr)
    return 1 if failed else 0
