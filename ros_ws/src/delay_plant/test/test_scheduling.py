"""The realtime requests to the operating system, and the paced loop (no ROS: a fake executor)."""

from __future__ import annotations

import os
import struct
import threading
from pathlib import Path

import pytest

from delay_plant.scheduling import CpuLatencyRequest, request_fifo_priority
from delay_plant.spinning import BEHIND_SLEEP, spin_paced


def test_priority_zero_asks_nothing_and_out_of_range_is_refused() -> None:
    grant = request_fifo_priority(0)
    assert grant.requested == '' and not grant.granted
    for bad in (-1, 100):
        with pytest.raises(ValueError, match='realtime_priority'):
            request_fifo_priority(bad)


@pytest.mark.skipif(not hasattr(os, 'sched_getscheduler'), reason='Linux scheduling only')
def test_fifo_grant_matches_the_thread_policy() -> None:
    """Granted exactly when the calling thread (only it) is then under SCHED_FIFO."""
    seen: dict[str, object] = {}

    def worker() -> None:
        seen['grant'] = request_fifo_priority(1)
        seen['policy'] = os.sched_getscheduler(0)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join()
    grant = seen['grant']
    assert grant.requested == 'SCHED_FIFO 1'  # type: ignore[attr-defined]
    assert grant.granted == (seen['policy'] == os.SCHED_FIFO)  # type: ignore[attr-defined]
    if not grant.granted:  # type: ignore[attr-defined]
        assert 'not permitted' in grant.detail or 'refused' in grant.detail  # type: ignore
    assert os.sched_getscheduler(0) != os.SCHED_FIFO  # this thread is untouched


def test_latency_request_is_written_held_and_released(tmp_path: Path) -> None:
    device = tmp_path / 'cpu_dma_latency'
    device.write_bytes(b'')
    request = CpuLatencyRequest(0, device=str(device))
    grant = request.hold()
    assert grant.granted and request.held and grant.detail == 'cpu_dma_latency 0 us'
    assert struct.unpack('i', device.read_bytes()) == (0,)
    request.release()
    request.release()  # twice is fine
    assert not request.held


def test_latency_request_refused_names_the_device_and_negative_asks_nothing(tmp_path) -> None:
    missing = tmp_path / 'none'
    grant = CpuLatencyRequest(0, device=str(missing)).hold()
    assert not grant.granted and str(missing) in grant.detail
    nothing = CpuLatencyRequest(-1, device=str(missing))
    assert nothing.hold().requested == '' and not nothing.held


class _Context:
    def __init__(self) -> None:
        self.alive = True

    def ok(self) -> bool:
        return self.alive


class _FakeExecutor:
    """Records each spin_once timeout and advances the fake clock by it (or by 1 us)."""

    def __init__(self, clock: list[float]) -> None:
        self.context = _Context()
        self.clock = clock
        self.timeouts: list[float] = []

    def spin_once(self, timeout_sec: float | None = None) -> None:
        assert timeout_sec is not None and timeout_sec >= 0.0
        self.timeouts.append(timeout_sec)
        self.clock[0] += max(timeout_sec, 1e-6)


def test_paced_loop_steps_at_each_deadline_and_polls_only_the_last_stretch() -> None:
    now = [0.0]
    executor = _FakeExecutor(now)
    period, busy = 1e-3, 2e-4
    steps: list[float] = []

    def next_due() -> float | None:
        return 0.1 + len(steps) * period if now[0] > 0.0 else None  # first: not started

    spin_paced(executor, lambda: len(steps) == 5, next_due, lambda: steps.append(now[0]),
               busy_wait=busy, clock=lambda: now[0])
    assert len(steps) == 5
    for k, t in enumerate(steps):  # each step at its deadline, at most one poll late
        assert 0.0 <= t - (0.1 + k * period) <= 1.01e-6
    sleeping = [t for t in executor.timeouts if t > 0.0]
    assert sleeping[0] == 0.05 and max(sleeping) <= 0.05  # not started, then <= SPIN_TIMEOUT
    # between two deadlines it sleeps period - busy at most, then polls with timeout 0
    assert all(t <= period - busy + 1e-9 for t in sleeping[-4:])
    assert executor.timeouts.count(0.0) >= 4 * int(busy / 1e-6) - 8


def test_paced_loop_behind_schedule_takes_messages_and_never_spins_without_blocking() -> None:
    now = [1.0]
    executor = _FakeExecutor(now)
    steps: list[int] = []
    slept: list[float] = []
    spin_paced(executor, lambda: len(steps) == 3, lambda: 0.0, lambda: steps.append(1),
               clock=lambda: now[0], sleep=slept.append)
    assert steps == [1, 1, 1] and executor.timeouts == [0.0, 0.0, 0.0]
    assert slept == [BEHIND_SLEEP] * 3  # behind: it blocks once per step all the same


def test_paced_loop_on_schedule_does_not_sleep_after_a_step() -> None:
    now = [0.0]
    executor = _FakeExecutor(now)
    steps: list[float] = []
    slept: list[float] = []
    spin_paced(executor, lambda: len(steps) == 3, lambda: 0.01 * (len(steps) + 1),
               lambda: steps.append(now[0]), clock=lambda: now[0], sleep=slept.append)
    assert len(steps) == 3 and slept == []


def test_paced_loop_ends_with_the_context() -> None:
    now = [0.0]
    executor = _FakeExecutor(now)
    executor.context.alive = False
    spin_paced(executor, lambda: False, lambda: 0.0, lambda: pytest.fail('stepped'),
               clock=lambda: now[0])
