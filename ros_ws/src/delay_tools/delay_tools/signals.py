"""A recorded run as numpy arrays: the loop topics of a bag decoded and stacked by stamp."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore

from .bagread import read_messages, read_metadata_records
from .errors import BagError

FloatArray = NDArray[np.float64]
JOINT_STATE = 'sensor_msgs/msg/JointState'


@dataclass
class JointStateSeries:
    """One JointState topic: arrays over messages in receive order.

    ``stamp_ns`` (N,) header stamps; ``log_time_ns`` (N,) receive times; ``position``,
    ``velocity``, ``effort`` (N, n) with NaN where a message had no such field.
    """

    names: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    log_time_ns: NDArray[np.int64]
    publish_time_ns: NDArray[np.int64]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray


@dataclass
class RunSignals:
    """The decoded loop topics of one bag, plus its MCAP metadata records."""

    path: Path
    series: dict[str, JointStateSeries]
    counts: dict[str, int]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    plant_diagnostics: dict[str, str] = field(default_factory=dict)

    def manifest(self) -> dict[str, object]:
        """The run manifest with JSON values decoded."""
        raw = self.metadata.get('delay_loop_manifest', {})
        out: dict[str, object] = {}
        for key, value in raw.items():
            try:
                out[key] = json.loads(value)
            except json.JSONDecodeError:
                out[key] = value
        return out


def _column(values: list, n: int) -> list[float]:
    return list(values) if len(values) == n else [float('nan')] * n


def load_signals(path: str | Path) -> RunSignals:
    """Decode every JointState topic of a bag (directory or .mcap) into arrays.

    Raises:
        BagError: missing/corrupt bag, or JointState messages whose joint names change mid-topic.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    rows: dict[str, dict[str, list]] = {}
    counts: dict[str, int] = {}
    plant_diag: dict[str, str] = {}
    for msg in read_messages(path):
        counts[msg.topic] = counts.get(msg.topic, 0) + 1
        if msg.msgtype == JOINT_STATE:
            js = store.deserialize_cdr(msg.data, JOINT_STATE)
            names = tuple(js.name)
            acc = rows.setdefault(msg.topic, {'names': names, 'stamp': [], 'log': [], 'pub': [],
                                              'position': [], 'velocity': [], 'effort': []})
            if names != acc['names']:
                raise BagError(f'{msg.topic}: joint names change from {acc["names"]} to {names}')
            n = len(names)
            acc['stamp'].append(js.header.stamp.sec * 1_000_000_000 + js.header.stamp.nanosec)
            acc['log'].append(msg.log_time_ns)
            acc['pub'].append(msg.publish_time_ns)
            acc['position'].append(_column(js.position, n))
            acc['velocity'].append(_column(js.velocity, n))
            acc['effort'].append(_column(js.effort, n))
        elif msg.msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
            diag = store.deserialize_cdr(msg.data, msg.msgtype)
            for status in diag.status:
                if status.name == 'plant':
                    plant_diag = {kv.key: kv.value for kv in status.values}
                    plant_diag['message'] = status.message
    series = {}
    for topic, acc in rows.items():
        n = len(acc['names'])
        series[topic] = JointStateSeries(
            names=acc['names'],
            stamp_ns=np.asarray(acc['stamp'], dtype=np.int64),
            log_time_ns=np.asarray(acc['log'], dtype=np.int64),
            publish_time_ns=np.asarray(acc['pub'], dtype=np.int64),
            position=np.asarray(acc['position'], dtype=np.float64).reshape(-1, n),
            velocity=np.asarray(acc['velocity'], dtype=np.float64).reshape(-1, n),
            effort=np.asarray(acc['effort'], dtype=np.float64).reshape(-1, n),
        )
    return RunSignals(Path(path), series, counts, read_metadata_records(path), plant_diag)
