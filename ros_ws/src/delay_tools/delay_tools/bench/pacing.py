"""The realtime floor: the plant's pacing loop with nothing to do, in a process of its own.

``python -m delay_tools.bench.pacing --rate 1000 --seconds 20`` paces an empty step at ``rate``
exactly as the realtime plant does (:func:`delay_plant.spinning.spin_paced` over an events
executor holding one idle node, the same busy-wait, SCHED_FIFO priority and CPU latency
request), and prints one JSON object: the period statistics of
:func:`delay_plant.protocol.period_statistics` and what the operating system granted. It is the
best on-time figure this machine gives a paced rclpy process; the realtime plant is measured
against it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import rclpy
from rclpy.node import Node

from delay_plant.protocol import period_statistics
from delay_plant.ros_common import set_ros_environment_defaults
from delay_plant.scheduling import CpuLatencyRequest, grant_text, request_realtime
from delay_plant.spinning import capped_busy_wait, make_executor, spin_paced
from delay_plant.timebase import seconds_from_ns


def pace(rate_hz: float, seconds: float, *, priority: int = 50, latency_us: int = 0,
         busy_wait: float = 0.00015) -> dict[str, object]:
    """Pace an empty step at ``rate_hz`` (Hz) for ``seconds`` (s) of wall time.

    Returns:
        The period statistics, ``steps`` and the grants (``realtime_priority``,
        ``cpu_dma_latency``: granted text or ``not granted: ...``).

    Raises:
        ValueError: a non-positive rate or duration.
    """
    if not rate_hz > 0 or not seconds > 0:
        raise ValueError(f'rate_hz and seconds must be > 0, got {rate_hz} and {seconds}')
    period_ns = int(round(1e9 / rate_hz))
    total = int(round(seconds * rate_hz))
    node = Node('pacing_floor')
    executor = make_executor(context=node.context, strategy='events')
    executor.add_node(node)
    latency = CpuLatencyRequest(latency_us)
    walls: list[float] = []
    # after the executor, as the plant does
    grants = {key: grant_text(grant) for key, grant in request_realtime(priority, latency).items()}
    period_s = seconds_from_ns(period_ns)
    base = time.monotonic() + 0.1
    try:
        spin_paced(executor, lambda: len(walls) >= total, lambda: base + len(walls) * period_s,
                   lambda: walls.append(time.monotonic()),
                   busy_wait=capped_busy_wait(busy_wait, period_s))
    finally:
        latency.release()
        executor.shutdown()
        node.destroy_node()
    return {'rate_hz': rate_hz, 'steps': len(walls), **period_statistics(walls, period_ns),
            **grants}


def main(args: Sequence[str] | None = None) -> int:
    """Entry point; prints the JSON object of :func:`pace`."""
    parser = argparse.ArgumentParser(prog='python -m delay_tools.bench.pacing')
    parser.add_argument('--rate', type=float, default=1000.0, help='Hz (1000)')
    parser.add_argument('--seconds', type=float, default=20.0, help='wall time, s (20)')
    parser.add_argument('--priority', type=int, default=50, help='SCHED_FIFO priority (50)')
    parser.add_argument('--latency', type=int, default=0, help='cpu_dma_latency, us (0)')
    parser.add_argument('--busy-wait', type=float, default=0.00015, help='s (0.00015)')
    opts, ros_args = parser.parse_known_args(args)
    set_ros_environment_defaults()
    rclpy.init(args=ros_args)
    try:
        print(json.dumps(pace(opts.rate, opts.seconds, priority=opts.priority,
                              latency_us=opts.latency, busy_wait=opts.busy_wait)))
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
