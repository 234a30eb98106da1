"""The one CDR codec (bags/cdr.py), the block reader (bags/reader.py) and the analysis helpers.

The encoders are checked against rosbags' ``serialize_cdr`` (an independent implementation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from delay_tools.analysis.align import match_stamps, tracking_error
from delay_tools.analysis.metrics import max_abs, rms
from delay_tools.bags.cdr import (
    byte_order,
    clock_cdr,
    decode_clock,
    decode_diagnostic_array,
    diagnostic_array_cdr,
    header_stamp_ns,
    joint_state_cdr,
)
from delay_tools.bags.reader import MessageBlock, bag_layout, read_blocks, topic_counts
from delay_tools.bags.writer import BagWriter

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
DIAG = 'diagnostic_msgs/msg/DiagnosticArray'


def _time(ns: int):  # noqa: ANN202
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def test_encoders_equal_rosbags_serialize_cdr() -> None:
    stamp = 12_345_678_901
    assert clock_cdr(stamp) == bytes(TS.serialize_cdr(
        T['rosgraph_msgs/msg/Clock'](clock=_time(stamp)), 'rosgraph_msgs/msg/Clock'))
    statuses = [(2, 'plant', 'stopped', 'sim', {'a': '1', 'long key': 'x' * 13}),
                (0, 'relay', '', '', {})]
    kv = T['diagnostic_msgs/msg/KeyValue']
    msg = T[DIAG](header=T['std_msgs/msg/Header'](stamp=_time(stamp), frame_id=''),
                  status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
                      level=level, name=name, message=message, hardware_id=hw,
                      values=[kv(key=k, value=v) for k, v in values.items()])
                      for level, name, message, hw, values in statuses])
    data = diagnostic_array_cdr(stamp, statuses)
    assert data == bytes(TS.serialize_cdr(msg, DIAG))
    assert decode_diagnostic_array(data)[0] == stamp == decode_clock(clock_cdr(stamp))
    assert header_stamp_ns(joint_state_cdr(stamp, ('a',), (1.0,), (), ())) == stamp
    assert byte_order(b'\x00\x01\x00\x00') == '<' and byte_order(b'\x00\x00\x00\x00') == '>'
    with pytest.raises(ValueError, match='encapsulation'):
        byte_order(b'\x00\x07\x00\x00')


def test_read_blocks_hands_out_every_message(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    with BagWriter(bag, chunk_size=1024) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k in range(500):
            writer.write('/clock', clock_cdr(k * 1000), k)
    storage, files = bag_layout(bag)
    assert storage == 'mcap' and len(files) == 1
    blocks = [r for r in read_blocks(files[0], batch_bytes=2048) if isinstance(r, MessageBlock)]
    assert len(blocks) > 1
    stamps = np.concatenate([[decode_clock(b.buf[s:s + n].tobytes())
                              for s, n in zip(b.start, b.length)] for b in blocks])
    np.testing.assert_array_equal(stamps, np.arange(500) * 1000)
    np.testing.assert_array_equal(np.concatenate([b.log_time_ns for b in blocks]),
                                  np.arange(500))
    assert sum(len(b.start) for b in blocks) == topic_counts(bag)['/clock'] == 500


def test_error_metrics_and_stamp_matching() -> None:
    q, q_r = np.array([[1.0, 0.0]]), np.array([[0.25, 0.5]])
    np.testing.assert_array_equal(tracking_error(q, q_r), [[0.75, -0.5]])  # e = q - q_r
    assert rms(np.array([3.0, -4.0])) == pytest.approx(np.sqrt(12.5))
    assert max_abs(np.array([3.0, -4.0])) == 4.0
    assert rms(np.zeros(0)) is None and max_abs(np.zeros(0)) is None
    index, hit = match_stamps(np.array([5, 7, 9]), np.array([9, 5, 5]))
    assert hit.tolist() == [True, False, True] and index[hit].tolist() == [1, 0]
    assert match_stamps(np.array([1]), np.zeros(0, np.int64))[1].tolist() == [False]
