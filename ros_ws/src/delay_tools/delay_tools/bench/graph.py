"""``python -m delay_tools bench``: loop speed of the graph against the transport floor.

Measured side by side in one run, interleaved, medians over repeats:
  * lockstep steps/s of plant + relay + controller, in one process (EventsExecutor) and as three
    processes (SingleThreadedExecutor each), without the recorder;
  * the same three hops with the same messages and no computation (:mod:`delay_tools.bench.pingpong`);
  * their ratio (target: graph >= 80 % of the floor);
  * the in-process graph with the recorder, and the offline simulator's steps/s.
"""

from __future__ import annotations

import json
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
from delay_tools.progress import step


def _fresh_context() -> Any:
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    return context


def _spin(executor: Any, future: Any, timeout: float) -> None:
    end = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > end:
            raise TimeoutError('benchmark run did not finish')
        executor.spin_once(timeout_sec=0.05)


def inprocess_graph(steps: int, *, record: bool = False) -> float:
    """Lockstep steps/s of the graph in one process (EventsExecutor)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from delay_controller.controller_node import ControllerNode
    from delay_plant.plant_node import PlantNode
    from delay_tools.launch.parameters import node_parameters
    from delay_tools.recorder_node import RecorderNode
    from delay_tools.relay_node import RelayNode
    classes = {'plant': PlantNode, 'relay': RelayNode, 'controller': ControllerNode,
               'recorder': RecorderNode}
    context = _fresh_context()
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Scenario(duration=(steps - 1) / 1000.0)
        params = node_parameters(scenario, Path(tmp) / 'bag', record=record)
        if record:
            params['recorder']['message_info'] = False
        nodes = {name: classes[name](context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()]) for name, values in params.items()}
        executor = EventsExecutor(context=context)
        for node in nodes.values():
            executor.add_node(node)
        try:
            _spin(executor, nodes['plant'].finished, 300.0)
            if record:
                _spin(executor, nodes['recorder'].finished, 60.0)
                nodes['recorder'].close()
            plant = nodes['plant']
            rate = plant.published / plant.wall_seconds
        finally:
            executor.shutdown()
            for node in nodes.values():
                node.destroy_node()
            rclpy.try_shutdown(context=context)
    return rate


def inprocess_floor(steps: int) -> float:
    """Lockstep steps/s of the bare three-hop ping-pong in one process (EventsExecutor)."""
    import rclpy
    from rclpy.experimental import EventsExecutor

    from delay_tools.bench.pingpong import Forwarder, Responder, Source
    context = _fresh_context()
    source = Source(steps, context=context)
    nodes = [source, Forwarder(context=context), Responder(context=context)]
    executor = EventsExecutor(context=context)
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


def multiprocess_graph(steps: int) -> float:
    """Lockstep steps/s of plant, relay, controller as three processes (no recorder)."""
    from delay_tools.launch.launcher import launch
    with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / 'log', 'w+') as log:
        result = launch(Scenario(duration=(steps - 1) / 1000.0), Path(tmp) / 'bag', record=False,
                        log_stream=log)
        log.seek(0)
        text = log.read()
    match = re.search(r'finished: (\d+) ticks, \d+ periods in ([0-9.]+) s wall', text)
    if not result.ok or match is None:
        raise RuntimeError(f'multi-process graph failed: {result.returncodes}\n{text[-2000:]}')
    return int(match.group(1)) / float(match.group(2))


def multiprocess_floor(steps: int) -> float:
    """Lockstep steps/s of the bare ping-pong as three processes."""
    from delay_tools.launch.launcher import child_environment
    env = child_environment()
    base = [sys.executable, '-m', 'delay_tools.bench.pingpong']
    others = [subprocess.Popen(base + ['--role', role], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL) for role in ('forwarder', 'responder')]
    try:
        out = subprocess.run(base + ['--role', 'source', '--steps', str(steps)], env=env,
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


def offline(steps: int) -> float:
    """Steps/s of the offline simulator on the default scenario."""
    from delay_tools.loop.simulator import simulate
    start = time.perf_counter()
    simulate(Scenario(duration=(steps - 1) / 1000.0))
    return steps / (time.perf_counter() - start)


def bench_main(args: Any) -> int:
    """Run every measurement ``repeats`` times, interleaved; print medians and ratios."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from delay_tools.launch.domains import ensure_domain_id
    ensure_domain_id()
    cases: dict[str, Callable[[int], float]] = {
        'inprocess_graph': inprocess_graph,
        'inprocess_floor': inprocess_floor,
        'multiprocess_graph': multiprocess_graph,
        'multiprocess_floor': multiprocess_floor,
        'inprocess_graph_recorded': lambda n: inprocess_graph(n, record=True),
        'offline_simulator': offline,
    }
    if getattr(args, 'cases', None):
        wanted = args.cases.split(',')
        unknown = set(wanted) - set(cases)
        if unknown:
            print(f'bench: unknown case(s) {sorted(unknown)}; known: {sorted(cases)}',
                  file=sys.stderr)
            return 2
        cases = {name: cases[name] for name in wanted}
    samples: dict[str, list[float]] = {name: [] for name in cases}
    for repeat in range(args.repeats):
        for name, case in cases.items():
            value = case(args.steps)
            step(f'{name} {value:.0f} steps/s')
            samples[name].append(value)
            print(f'bench: repeat {repeat + 1}/{args.repeats} {name}: {value:.1f} steps/s',
                  file=sys.stderr)
    med = {name: statistics.median(values) for name, values in samples.items()}
    def paired(graph: str, floor: str) -> float | None:
        if graph not in samples or floor not in samples:
            return None
        return statistics.median(g / f for g, f in zip(samples[graph], samples[floor]))
    report = {
        'steps': args.steps, 'repeats': args.repeats,
        'median_steps_per_second': med, 'samples': samples,
        'ratio_inprocess_graph_to_floor': paired('inprocess_graph', 'inprocess_floor'),
        'ratio_multiprocess_graph_to_floor': paired('multiprocess_graph', 'multiprocess_floor'),
        'cpu_count': os.cpu_count(), 'load_average': os.getloadavg(),
    }
    if args.json:
        print(json.dumps(report, sort_keys=True))
        return 0
    print(f"{'case':<28}{'median steps/s':>16}   samples")
    for name, value in med.items():
        shown = ', '.join(f'{v:.0f}' for v in samples[name])
        print(f'{name:<28}{value:>16.1f}   {shown}')
    for label, key in (('in-process', 'ratio_inprocess_graph_to_floor'),
                       ('multi-process', 'ratio_multiprocess_graph_to_floor')):
        if report[key] is not None:
            print(f'graph / floor, {label + ":":<15}{report[key]:.3f} '
                  '(median of paired ratios; target >= 0.80)')
    print(f'load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores')
    return 0
