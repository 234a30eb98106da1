"""A recorded run as numpy arrays: the loop topics of a bag decoded and stacked by stamp.

Reading is built for speed (a bag of 100 k messages in well under a second):

* MCAP storage files are read by :func:`delay_tools.bags.reader.read_blocks` (the ``mcap``
  library's StreamReader: records, chunk decompression and CRCs), which hands out whole
  decompressed chunks as arrays of message offsets: no Python object is created per message.
* All messages of one topic with the same CDR length and the same *layout* (encapsulation, frame_id
  length, joint names, array lengths) are decoded together: the bytes are gathered into an
  ``(M, L)`` ``uint8`` matrix and the stamp and the ``float64`` arrays are viewed out of its
  columns. The layout is read from one message with the CDR codec of
  :mod:`delay_tools.bags.cdr` (:func:`~delay_tools.bags.cdr.joint_state_layout`), which also
  decodes ``/clock`` and ``/diagnostics`` (both byte orders, XCDR1 alignment).

Bags in other storage (rosbag2 ``sqlite3``, file-compressed MCAP) are read through rosbags'
:class:`rosbags.rosbag2.Reader` and then decoded the same way.
"""

from __future__ import annotations

import json
import struct
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from mcap.records import Channel, Schema
from numpy.typing import NDArray

from delay_plant.timebase import NS_PER_S
from delay_tools.bags.cdr import (
    CdrReader,
    JointStateLayout,
    decode_clock,
    decode_diagnostic_array,
    joint_state_layout,
)
from delay_tools.bags.reader import (
    BATCH_BYTES,
    MessageBlock,
    bag_layout,
    gather_rows,
    read_blocks,
)
from delay_tools.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Callable, Collection

__all__ = [
    'CLOCK',
    'DIAGNOSTIC_ARRAY',
    'JOINT_STATE',
    'ClockSeries',
    'DiagnosticStatusRecord',
    'JointStateSeries',
    'RunSignals',
    'load_signals',
    'parse_json_value',
]

FloatArray = NDArray[np.float64]
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
_DECODED_TYPES = (JOINT_STATE, CLOCK, DIAGNOSTIC_ARRAY)

_BATCH_BYTES = BATCH_BYTES  # decompressed bytes decoded per vectorised batch (tests lower it)


# ---------------------------------------------------------------------------------- data classes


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
    #: (N,) true where a message's position, velocity or effort array had neither n entries
    #: nor none (a malformed message: its field is NaN here, flagged, never read as data).
    wrong_length: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def duplicate_names(self) -> bool:
        """The joint names repeat a joint (the messages cannot say which value is whose)."""
        return len(set(self.names)) != len(self.names)


@dataclass
class ClockSeries:
    """``/clock``: the clock values (ns) and their receive / publish times (ns), shape (N,)."""

    stamp_ns: NDArray[np.int64]
    log_time_ns: NDArray[np.int64]
    publish_time_ns: NDArray[np.int64]


class DiagnosticStatusRecord(NamedTuple):
    """One ``diagnostic_msgs/DiagnosticStatus`` of a recorded DiagnosticArray."""

    topic: str
    stamp_ns: int
    log_time_ns: int
    level: int
    name: str
    message: str
    hardware_id: str
    values: dict[str, str]


@dataclass
class RunSignals:
    """The decoded loop topics of one bag, plus its MCAP metadata records.

    ``series``: JointState topic -> arrays; ``counts``: messages per topic (every topic);
    ``types``: topic -> message type; ``clock``: the ``/clock`` topic (``None`` if absent);
    ``diagnostics``: every DiagnosticStatus in receive order; ``plant_diagnostics``: the key/values
    (plus ``message``) of the last status named ``plant``; ``storage``: ``mcap`` or the rosbag2
    storage read through rosbags; ``bytes_read``: size of the storage files.
    """

    path: Path
    series: dict[str, JointStateSeries]
    counts: dict[str, int]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    plant_diagnostics: dict[str, str] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    clock: ClockSeries | None = None
    diagnostics: list[DiagnosticStatusRecord] = field(default_factory=list)
    storage: str = 'mcap'
    bytes_read: int = 0

    @property
    def message_count(self) -> int:
        """Messages in the bag (every topic)."""
        return sum(self.counts.values())

    def manifest(self) -> dict[str, object]:
        """The run manifest with JSON values decoded."""
        raw = self.metadata.get('delay_loop_manifest', {})
        return {key: parse_json_value(value) for key, value in raw.items()}


def parse_json_value(text: str | None) -> Any:
    """A metadata value decoded as JSON, the text itself if it is not JSON, ``None`` for ``None``.

    (MCAP metadata records map strings to strings; the recorder writes JSON values.)
    """
    if text is None:
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


class _Batch:
    """Messages gathered from one or more chunks: one buffer and per-message arrays."""

    __slots__ = ('buf', 'channel', 'length', 'log', 'pub', 'seq', 'start')

    def __init__(self, buf: NDArray[np.uint8], start: NDArray[np.int64], length: NDArray[np.int64],
                 channel: NDArray[np.int64], log: NDArray[np.int64], pub: NDArray[np.int64],
                 seq: NDArray[np.int64]) -> None:
        self.buf = buf
        self.start = start
        self.length = length
        self.channel = channel
        self.log = log
        self.pub = pub
        self.seq = seq


class _TopicAcc:
    """Decoded parts of one topic, concatenated and ordered at the end."""

    def __init__(self, topic: str, msgtype: str) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.count = 0
        self.names: tuple[str, ...] | None = None
        self.parts: list[dict[str, NDArray[Any]]] = []
        self.diag: list[tuple[int, int, int, bytes]] = []  # seq, log, pub, data

    def add_joint_states(self, batch: _Batch, sel: NDArray[np.intp]) -> None:
        lengths = batch.length[sel]
        for length in np.unique(lengths):
            group = sel[lengths == length]
            self._decode_group(batch, group, int(length))

    def _layout_of(self, batch: _Batch, index: int, row: NDArray[np.uint8]) -> JointStateLayout:
        try:
            layout, _, _ = joint_state_layout(row.tobytes())
        except ValueError as exc:
            msg = (f'{self.topic}: message {int(batch.seq[index])} is not a valid JointState '
                   f'({exc}); the bag is corrupt')
            raise BagError(msg) from None
        self._check_names(layout.names)
        return layout

    def _decode_group(self, batch: _Batch, group: NDArray[np.intp], length: int) -> None:
        """Decode messages of one length: one template per distinct layout, rows in bulk."""
        mat = gather_rows(batch.buf, batch.start[group], length)
        pending = np.arange(len(group))
        for _ in range(64):
            if not len(pending):
                return
            first = pending[0]
            layout = self._layout_of(batch, group[first], mat[first])
            cols = np.concatenate([np.arange(a, b) for a, b in layout.skeleton])
            same = (mat[pending][:, cols] == mat[first, cols]).all(axis=1)
            rows = pending[same]
            self._emit(batch, group[rows], mat[rows], layout)
            pending = pending[~same]
        for row in pending:  # pathological (> 64 layouts of one length): one by one
            layout = self._layout_of(batch, group[row], mat[row])
            self._emit(batch, group[[row]], mat[[row]], layout)

    def _check_names(self, names: tuple[str, ...]) -> None:
        if self.names is None:
            self.names = names
        elif names != self.names:
            msg = f'{self.topic}: joint names change from {self.names} to {names}'
            raise BagError(msg)

    def _emit(self, batch: _Batch, idx: NDArray[np.intp], mat: NDArray[np.uint8],
              layout: JointStateLayout) -> None:
        end = '<' if layout.little else '>'
        n = len(layout.names)
        sec = np.ascontiguousarray(mat[:, 4:8]).view(end + 'i4').reshape(-1).astype(np.int64)
        nsec = np.ascontiguousarray(mat[:, 8:12]).view(end + 'u4').reshape(-1).astype(np.int64)
        part: dict[str, NDArray[Any]] = {
            'seq': batch.seq[idx], 'log': batch.log[idx], 'pub': batch.pub[idx],
            'stamp': sec * NS_PER_S + nsec,
        }
        part['wrong_length'] = np.full(len(idx), any(
            count not in (0, n) for _, count in layout.arrays), dtype=bool)
        for key, (at, count) in zip(('position', 'velocity', 'effort'), layout.arrays):
            if count == n and n:
                block = np.ascontiguousarray(mat[:, at:at + 8 * n])
                part[key] = block.view(end + 'f8').reshape(-1, n).astype(np.float64)
            else:  # missing (or mis-sized) field: NaN, as before
                part[key] = np.full((len(idx), n), np.nan)
        self.parts.append(part)

    def add_clock(self, batch: _Batch, sel: NDArray[np.intp]) -> None:
        lengths = batch.length[sel]
        for length in np.unique(lengths):
            group = sel[lengths == length]
            mat = gather_rows(batch.buf, batch.start[group], int(length))
            try:
                probe = CdrReader(mat[0].tobytes())
                probe.stamp_ns()
            except ValueError as exc:
                msg = f'{self.topic}: message is not a valid Clock ({exc}); the bag is corrupt'
                raise BagError(msg) from None
            end = probe.order
            kinds = mat[:, :4]
            if not (kinds == mat[0, :4]).all():
                stamps = np.array([decode_clock(row.tobytes()) for row in mat], dtype=np.int64)
            else:
                sec = np.ascontiguousarray(mat[:, 4:8]).view(end + 'i4').reshape(-1)
                nsec = np.ascontiguousarray(mat[:, 8:12]).view(end + 'u4').reshape(-1)
                stamps = sec.astype(np.int64) * NS_PER_S + nsec.astype(np.int64)
            self.parts.append({'seq': batch.seq[group], 'log': batch.log[group],
                               'pub': batch.pub[group], 'stamp': stamps})

    def add_raw(self, batch: _Batch, sel: NDArray[np.intp]) -> None:
        for i in sel:
            s = int(batch.start[i])
            self.diag.append((int(batch.seq[i]), int(batch.log[i]), int(batch.pub[i]),
                              batch.buf[s:s + int(batch.length[i])].tobytes()))

    def ordered(self) -> dict[str, NDArray[Any]]:
        """Concatenate the parts, ordered by receive time (ties: file order)."""
        if not self.parts:
            return {}
        out = {key: np.concatenate([p[key] for p in self.parts]) for key in self.parts[0]}
        order = np.lexsort((out['seq'], out['log']))
        if not (np.diff(order) > 0).all():
            out = {key: value[order] for key, value in out.items()}
        return out


class _Sink:
    """Routes batches of messages to per-topic accumulators."""

    def __init__(self, topics: Collection[str] | None) -> None:
        self.wanted = None if topics is None else set(topics)
        self.acc: dict[str, _TopicAcc] = {}
        self.counts: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self.seq = 0

    def topic(self, topic: str, msgtype: str) -> None:
        self.types.setdefault(topic, msgtype)
        self.counts.setdefault(topic, 0)

    def add(self, batch: _Batch, channels: dict[int, tuple[str, str]]) -> None:
        if len(batch.channel) == 0:
            return
        order = np.argsort(batch.channel, kind='stable')
        ids, first = np.unique(batch.channel[order], return_index=True)
        bounds = [*first.tolist(), len(order)]
        for k, cid in enumerate(ids.tolist()):
            sel = order[bounds[k]:bounds[k + 1]]
            try:
                topic, msgtype = channels[cid]
            except KeyError:
                msg = f'message on channel {cid} that has no Channel record (corrupt bag)'
                raise BagError(msg) from None
            self.counts[topic] = self.counts.get(topic, 0) + len(sel)
            if self.wanted is not None and topic not in self.wanted:
                continue
            if msgtype not in _DECODED_TYPES:
                continue
            acc = self.acc.get(topic)
            if acc is None:
                acc = self.acc[topic] = _TopicAcc(topic, msgtype)
            if msgtype == JOINT_STATE:
                acc.add_joint_states(batch, sel)
            elif msgtype == CLOCK:
                acc.add_clock(batch, sel)
            else:
                acc.add_raw(batch, sel)


# ---------------------------------------------------------------------------------- MCAP files


def _read_mcap(file: Path, sink: _Sink, metadata: dict[str, dict[str, str]],
               progress: Callable[[int, int], None] | None, done: int, total: int) -> None:
    """Route the messages of one MCAP file (read by :func:`read_blocks`) into ``sink``."""
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    for record in read_blocks(file, batch_bytes=_BATCH_BYTES):
        if isinstance(record, MessageBlock):
            seq = np.arange(sink.seq, sink.seq + len(record.start), dtype=np.int64)
            sink.seq += len(record.start)
            sink.add(_Batch(record.buf, record.start, record.length, record.channel_id,
                            record.log_time_ns, record.publish_time_ns, seq), channels)
            if progress is not None:
                progress(done + record.bytes_read, total)
        elif isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel):
            msgtype = schemas.get(record.schema_id, '') if record.schema_id else ''
            if record.message_encoding != 'cdr':
                msgtype = f'{msgtype} ({record.message_encoding})'  # never decoded as CDR
            channels[record.id] = (record.topic, msgtype)
            sink.topic(record.topic, msgtype)
        else:
            metadata[record.name] = dict(record.metadata)
    if progress is not None:
        progress(done + file.stat().st_size, total)


# ---------------------------------------------------------------------------------- bag layout


def _read_with_rosbags(path: Path, sink: _Sink) -> int:
    """Read a bag in another rosbag2 storage (sqlite3, compressed) through rosbags."""
    from rosbags.rosbag2 import Reader  # noqa: PLC0415 - slow import, rare path
    from rosbags.rosbag2.errors import ReaderError  # noqa: PLC0415

    try:
        with Reader(path) as reader:
            channels = {}
            for i, conn in enumerate(reader.connections):
                channels[i] = (conn.topic, conn.msgtype)
                sink.topic(conn.topic, conn.msgtype)
            index = {id(conn): i for i, conn in enumerate(reader.connections)}
            datas: list[bytes] = []
            chans: array[int] = array('q')
            logs: array[int] = array('q')
            for conn, timestamp, raw in reader.messages():
                datas.append(bytes(raw))
                chans.append(index[id(conn)])
                logs.append(timestamp)
    except ReaderError as exc:
        msg = f'Cannot read bag {str(path)!r} with rosbags: {exc}'
        raise BagError(msg) from exc
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1])).astype(np.int64) if len(datas) \
        else np.zeros(0, dtype=np.int64)
    buf = np.frombuffer(b''.join(datas), dtype=np.uint8) if datas else np.zeros(0, np.uint8)
    log = np.frombuffer(logs, dtype=np.int64).copy()
    sink.add(_Batch(buf, starts, lengths, np.frombuffer(chans, dtype=np.int64).copy(), log,
                    log.copy(), np.arange(len(datas), dtype=np.int64)), channels)
    return int(buf.nbytes)


# ---------------------------------------------------------------------------------- load_signals


def load_signals(path: str | Path, *, topics: Collection[str] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> RunSignals:
    """Decode every JointState topic of a bag (directory or .mcap) into arrays.

    Args:
        path: A rosbag2 bag directory (MCAP storage read directly; other storage through
            rosbags) or one ``.mcap`` file.
        topics: Decode only these topics (every topic is still counted).
        progress: Called as ``progress(bytes_done, bytes_total)`` while MCAP files are read.

    Returns:
        The run's signals; JointState topics in ``series``, ``/clock`` in ``clock``, every
        DiagnosticStatus in ``diagnostics``.

    Raises:
        BagError: missing/truncated/corrupt bag, or JointState messages whose joint names change
            mid-topic.

    """
    path = Path(path)
    storage, files = bag_layout(path)
    sink = _Sink(topics)
    metadata: dict[str, dict[str, str]] = {}
    if storage == 'mcap':
        sizes = [f.stat().st_size for f in files]
        total = sum(sizes)
        done = 0
        for file, size in zip(files, sizes):
            _read_mcap(file, sink, metadata, progress, done, total)
            done += size
    else:
        total = _read_with_rosbags(files[0], sink)
    return _assemble(path, sink, metadata, storage, total)


def _assemble(path: Path, sink: _Sink, metadata: dict[str, dict[str, str]], storage: str,
              total: int) -> RunSignals:
    series: dict[str, JointStateSeries] = {}
    clock: ClockSeries | None = None
    diagnostics: list[DiagnosticStatusRecord] = []
    raw_diag: list[tuple[int, int, int, bytes, str]] = []
    for topic, acc in sink.acc.items():
        if acc.msgtype == JOINT_STATE:
            data = acc.ordered()
            n = len(acc.names or ())
            if not data:
                continue
            series[topic] = JointStateSeries(
                names=acc.names or (), stamp_ns=data['stamp'], log_time_ns=data['log'],
                publish_time_ns=data['pub'], position=data['position'].reshape(-1, n),
                velocity=data['velocity'].reshape(-1, n), effort=data['effort'].reshape(-1, n),
                wrong_length=data['wrong_length'])
        elif acc.msgtype == CLOCK:
            data = acc.ordered()
            if data and (clock is None or topic == '/clock'):
                clock = ClockSeries(data['stamp'], data['log'], data['pub'])
        else:
            raw_diag.extend((*d, topic) for d in acc.diag)
    raw_diag.sort(key=lambda d: (d[1], d[0]))
    plant: dict[str, str] = {}
    for seq, log, _pub, raw, topic in raw_diag:
        try:
            stamp, statuses = decode_diagnostic_array(raw)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            msg = f'{topic}: message {seq} is not a valid DiagnosticArray ({exc}); corrupt bag'
            raise BagError(msg) from None
        for st in statuses:
            diagnostics.append(DiagnosticStatusRecord(topic, stamp, log, st['level'], st['name'],
                                                      st['message'], st['hardware_id'],
                                                      st['values']))
            if st['name'] == 'plant':
                plant = {**st['values'], 'message': st['message']}
    return RunSignals(path, series, dict(sink.counts), metadata, plant, dict(sink.types), clock,
                      diagnostics, storage, total)

