"""ROS-free tests of the relay's core (constant delay, sample-exact, initial history)."""

from __future__ import annotations

import pytest

from delay_tools.bags.cdr import header_stamp_ns
from delay_tools.errors import RelayError
from delay_tools.loop.delay_line import DelayLine

MS = 1_000_000


def test_lockstep_release_is_sample_exact_with_initial_history() -> None:
    line: DelayLine[int] = DelayLine(3 * MS)
    released = [line.push_and_release(k * MS, k)[1] for k in range(8)]
    assert released == [0, 0, 0, 0, 1, 2, 3, 4]


def test_delay_not_a_multiple_of_the_period_rounds_up_to_the_next_tick() -> None:
    line: DelayLine[int] = DelayLine(int(2.5 * MS))
    released = [line.push_and_release(k * MS, k)[1] for k in range(6)]
    # sample k is due at the first tick t >= k + 2.5 ms, i.e. k + 3
    assert released == [0, 0, 0, 0, 1, 2]


def test_zero_delay_passes_through() -> None:
    line: DelayLine[str] = DelayLine(0)
    assert [line.push_and_release(k * MS, str(k))[1] for k in range(3)] == ['0', '1', '2']


def test_realtime_pop_due_returns_each_sample_once_in_order() -> None:
    line: DelayLine[int] = DelayLine(2 * MS)
    for k in range(5):
        line.push(k * MS, k)
    assert [s for s, _ in line.pop_due(3 * MS)] == [0, MS]
    assert line.pop_due(3 * MS) == []
    assert [i for _, i in line.pop_due(10 * MS)] == [2, 3, 4]


def test_bad_input_is_rejected() -> None:
    with pytest.raises(RelayError, match='delay'):
        DelayLine(-1)
    line: DelayLine[int] = DelayLine(MS)
    with pytest.raises(RelayError, match='nothing to release'):
        line.release(0)
    line.push(5, 0)
    with pytest.raises(RelayError, match='not after'):
        line.push(5, 1)


def test_header_stamp_from_cdr() -> None:
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    js = store.types['sensor_msgs/msg/JointState']
    hdr = store.types['std_msgs/msg/Header']
    t = store.types['builtin_interfaces/msg/Time']
    import numpy as np
    msg = js(header=hdr(stamp=t(sec=12, nanosec=345), frame_id=''), name=['a'],
             position=np.array([1.0]), velocity=np.array([]), effort=np.array([]))
    data = bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    assert header_stamp_ns(data) == 12 * 1_000_000_000 + 345
    with pytest.raises(RelayError, match='too short'):
        header_stamp_ns(b'\x00\x01')


def test_last_stamp_is_the_newest_accepted_sample() -> None:
    line: DelayLine[str] = DelayLine(0)
    assert line.last_stamp is None
    line.push(5, 'a')
    line.note_dropped(7, 'b')
    assert line.last_stamp == 7
