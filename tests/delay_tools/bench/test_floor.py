"""The transport floor of ``bench``: the bare ping-pong over real DDS, with the recorder's floor."""

from __future__ import annotations

import time

import pytest

from delay_plant.spinning import make_executor
from delay_tools.bench.graph import multiprocess_floor
from delay_tools.bench.pingpong import TAKEN_TOPICS, Forwarder, Responder, Source, Taker

pytestmark = [pytest.mark.graph, pytest.mark.timeout(180)]


def test_ping_pong_with_the_taker_delivers_every_message_of_every_tick(ros_context) -> None:
    steps = 200
    source = Source(steps, taker=True, context=ros_context)
    taker = Taker(context=ros_context)
    nodes = [source, Forwarder(context=ros_context), Responder(context=ros_context)]
    executor = make_executor(context=ros_context, strategy='events')
    for node in nodes:
        executor.add_node(node)
    # The taker is not spun: it matches (so the source starts) and its queues fill
    try:
        end = time.monotonic() + 60
        while not source.finished.done():
            assert time.monotonic() < end, f'ping-pong stuck at tick {source.k}'
            executor.spin_once(timeout_sec=0.05)
        settle = time.monotonic() + 30  # a loaded machine delivers late
        while taker.taken < steps * len(TAKEN_TOPICS) and time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
            taker.take_all()
    finally:
        executor.shutdown()
        for node in (*nodes, taker):
            node.destroy_node()
    assert source.k == steps and source.steps_per_second > 0
    assert taker.taken == steps * len(TAKEN_TOPICS)  # every message of every tick, once


def test_four_process_floor_runs_and_reports_a_rate() -> None:
    assert multiprocess_floor(300, 'events', taker=True) > 0
