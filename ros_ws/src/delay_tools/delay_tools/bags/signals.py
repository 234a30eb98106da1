"""A recorded run as numpy arrays: the loop topics of a bag decoded and stacked by stamp.

Reading is built for speed (a bag of 100 k messages in well under a second):

* MCAP storage files are parsed here directly: the file is memory-mapped, every chunk is
  decompressed (zstd, lz4 or none; its CRC checked when the writer stored one) and its records are
  scanned once for their offsets. No Python object is created per message.
* All messages of one topic with the same CDR length and the same *layout* (encapsulation, frame_id
  length, joint names, array lengths) are decoded together: the bytes are gathered into an
  ``(M, L)`` ``uint8`` matrix and the stamp and the ``float64`` arrays are viewed out of its
  columns. The layout is read from one message with a plain struct-based CDR decoder
  (:func:`decode_joint_state`), which also handles any message whose layout differs.
* ``sensor_msgs/JointState``, ``rosgraph_msgs/Clock`` and ``diagnostic_msgs/DiagnosticArray`` are
  decoded by hand (both byte orders, XCDR1 alignment relative to the payload, padding bytes never
  looked at); the tests check every decoder against rosbags' ``deserialize_cdr``.

Bags in other storage (rosbag2 ``sqlite3``, file-compressed MCAP) are read through rosbags'
:class:`rosbags.rosbag2.Reader` and then decoded the same way.
"""

from __future__ import annotations

import json
import mmap
import struct
import zlib
from array import array
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import yaml
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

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
    'decode_clock',
    'decode_diagnostic_array',
    'decode_joint_state',
    'load_signals',
]

FloatArray = NDArray[np.float64]
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
_DECODED_TYPES = (JOINT_STATE, CLOCK, DIAGNOSTIC_ARRAY)

_MAGIC = b'\x89MCAP0\r\n'
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
_OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 0x07, 0x0C, 0x0F
_REC = struct.Struct('<BQ')  # opcode, record length
_CHUNK_HEAD = struct.Struct('<QQQII')  # start, end, uncompressed size, crc, compression length
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MSG_HEAD = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + log time 8 + publish time 8
_BATCH_BYTES = 8 << 20  # decompressed bytes decoded per vectorised batch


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
        out: dict[str, object] = {}
        for key, value in raw.items():
            try:
                out[key] = json.loads(value)
            except json.JSONDecodeError:
                out[key] = value
        return out


# ---------------------------------------------------------------------------------- CDR decoders


class _Cdr:
    """A cursor over one CDR buffer (XCDR1: alignment relative to the payload at offset 4)."""

    __slots__ = ('buf', 'end', 'origin', 'pos', 'pre')

    def __init__(self, buf: bytes | memoryview, start: int = 0, end: int | None = None) -> None:
        self.buf = buf
        self.end = len(buf) if end is None else end
        if self.end - start < 4:
            msg = f'CDR buffer of {self.end - start} bytes has no encapsulation header'
            raise ValueError(msg)
        kind = buf[start + 1]
        if buf[start] != 0 or kind not in (0, 1, 2, 3):
            msg = f'unknown CDR encapsulation 0x{buf[start]:02x}{kind:02x}'
            raise ValueError(msg)
        self.pre = '<' if kind & 1 else '>'
        self.origin = start + 4
        self.pos = start + 4

    def aligned(self, align: int) -> int:
        """The position of the next field of this alignment (padding skipped)."""
        return self.pos + (-(self.pos - self.origin)) % align

    def _take(self, size: int, align: int) -> int:
        at = self.aligned(align)
        if at + size > self.end:
            msg = f'CDR buffer ends at byte {self.end}, a field needs {at + size}'
            raise ValueError(msg)
        self.pos = at + size
        return at

    def u8(self) -> int:
        return self.buf[self._take(1, 1)]

    def u32(self) -> int:
        return int(struct.unpack_from(self.pre + 'I', self.buf, self._take(4, 4))[0])

    def i32(self) -> int:
        return int(struct.unpack_from(self.pre + 'i', self.buf, self._take(4, 4))[0])

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            return ''
        at = self._take(n, 1)
        raw = bytes(self.buf[at:at + n])
        if raw[-1:] != b'\x00':
            msg = f'CDR string at byte {at} is not NUL-terminated'
            raise ValueError(msg)
        return raw[:-1].decode('utf-8')

    def f64_array(self) -> tuple[int, int]:
        """Read a float64 sequence header; returns (offset of the data, count)."""
        n = self.u32()
        if n == 0:
            return self.pos, 0
        if n > self.end:
            msg = f'CDR sequence length {n} exceeds the buffer'
            raise ValueError(msg)
        return self._take(8 * n, 8), n


def _cursor(buf: bytes | memoryview, start: int = 0, end: int | None = None) -> _Cdr:
    return _Cdr(buf, start, end)


class _Layout(NamedTuple):
    """Where the fields of one JointState CDR buffer are (offsets relative to its start)."""

    little: bool
    names: tuple[str, ...]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]  # (offset, count) p, v, e
    skeleton: tuple[tuple[int, int], ...]  # byte ranges that must be equal for the same layout


def _joint_state_layout(buf: bytes | memoryview, start: int = 0,
                        end: int | None = None) -> tuple[_Layout, int, str]:
    """Parse one JointState; returns its layout, the stamp (ns) and the frame id."""
    cur = _cursor(buf, start, end)
    skeleton: list[tuple[int, int]] = [(0, 4)]
    sec = cur.i32()
    nsec = cur.u32()
    mark = cur.pos
    frame = cur.string()
    skeleton.append((mark - start, mark - start + 4))  # frame_id length (not its characters)
    mark = cur.aligned(4)
    count = cur.u32()
    names = []
    for _ in range(count):
        s_at = cur.aligned(4)
        names.append(cur.string())
        skeleton.append((s_at - start, cur.pos - start))
    skeleton.append((mark - start, mark - start + 4))
    arrays = []
    for _ in range(3):
        c_at = cur.aligned(4)
        at, n = cur.f64_array()
        skeleton.append((c_at - start, c_at - start + 4))
        arrays.append((at - start, n))
    layout = _Layout(cur.pre == '<', tuple(names), tuple(arrays), tuple(skeleton))  # type: ignore[arg-type]
    return layout, sec * 1_000_000_000 + nsec, frame


def decode_joint_state(data: bytes | memoryview) -> dict[str, Any]:
    """Decode one ``sensor_msgs/msg/JointState`` CDR buffer (either byte order).

    Returns:
        ``stamp_ns`` (int), ``frame_id`` (str), ``name`` (tuple of str) and ``position``,
        ``velocity``, ``effort`` (1-D float64 arrays, possibly empty).

    Raises:
        ValueError: The buffer is too short or not a JointState.

    """
    layout, stamp, frame = _joint_state_layout(data)
    dtype = '<f8' if layout.little else '>f8'
    arrays = [np.frombuffer(data, dtype=dtype, count=n, offset=at).astype(np.float64)
              if n else np.zeros(0) for at, n in layout.arrays]
    return {'stamp_ns': stamp, 'frame_id': frame, 'name': layout.names,
            'position': arrays[0], 'velocity': arrays[1], 'effort': arrays[2]}


def decode_clock(data: bytes | memoryview) -> int:
    """Decode one ``rosgraph_msgs/msg/Clock`` CDR buffer into the clock value in ns.

    Raises:
        ValueError: The buffer is too short or has an unknown encapsulation.

    """
    cur = _cursor(data)
    sec = cur.i32()
    return sec * 1_000_000_000 + cur.u32()


def decode_diagnostic_array(data: bytes | memoryview) -> tuple[int, list[dict[str, Any]]]:
    """Decode one ``diagnostic_msgs/msg/DiagnosticArray`` CDR buffer.

    Returns:
        The header stamp (ns) and one dict per status: ``level`` (int), ``name``, ``message``,
        ``hardware_id`` (str) and ``values`` (dict str -> str, in message order).

    Raises:
        ValueError: The buffer is too short or not a DiagnosticArray.

    """
    cur = _cursor(data)
    sec = cur.i32()
    stamp = sec * 1_000_000_000 + cur.u32()
    cur.string()  # frame_id
    statuses = []
    for _ in range(cur.u32()):
        level = cur.u8()
        name = cur.string()
        message = cur.string()
        hardware_id = cur.string()
        values = {}
        for _ in range(cur.u32()):
            key = cur.string()
            values[key] = cur.string()
        statuses.append({'level': level, 'name': name, 'message': message,
                         'hardware_id': hardware_id, 'values': values})
    return stamp, statuses


# ---------------------------------------------------------------------------------- batches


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


def _gather(buf: NDArray[np.uint8], start: NDArray[np.int64], width: int) -> NDArray[np.uint8]:
    """Bytes ``buf[start[i] : start[i] + width]`` of every i as an (M, width) matrix."""
    if width == 0 or len(start) == 0 or len(buf) < width:
        return np.zeros((len(start), width), dtype=np.uint8)
    # Rows of a zero-copy sliding window: numpy copies each row with one memcpy (about 10x
    # faster than an element-wise (M, width) fancy index).
    return sliding_window_view(buf, width)[start.astype(np.intp)]


def _field(buf: NDArray[np.uint8], start: NDArray[np.int64], dtype: str) -> NDArray[Any]:
    """A fixed-width little-endian field at ``start`` of every message, as a (M,) array."""
    width = np.dtype(dtype).itemsize
    return _gather(buf, start, width).view(dtype).reshape(-1)


def _batch_from_records(buf: NDArray[np.uint8], offsets: NDArray[np.int64],
                        seq0: int) -> _Batch:
    """A batch from MCAP Message record offsets into ``buf``."""
    length = _field(buf, offsets + 1, '<u8').astype(np.int64) - (_MSG_HEAD - 9)
    return _Batch(buf, offsets + _MSG_HEAD, length,
                  _field(buf, offsets + 9, '<u2').astype(np.int64),
                  _field(buf, offsets + 15, '<u8').astype(np.int64),
                  _field(buf, offsets + 23, '<u8').astype(np.int64),
                  np.arange(seq0, seq0 + len(offsets), dtype=np.int64))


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

    def _layout_of(self, batch: _Batch, index: int, row: NDArray[np.uint8]) -> _Layout:
        try:
            layout, _, _ = _joint_state_layout(row.tobytes())
        except ValueError as exc:
            msg = (f'{self.topic}: message {int(batch.seq[index])} is not a valid JointState '
                   f'({exc}); the bag is corrupt')
            raise BagError(msg) from None
        self._check_names(layout.names)
        return layout

    def _decode_group(self, batch: _Batch, group: NDArray[np.intp], length: int) -> None:
        """Decode messages of one length: one template per distinct layout, rows in bulk."""
        mat = _gather(batch.buf, batch.start[group], length)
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
              layout: _Layout) -> None:
        end = '<' if layout.little else '>'
        n = len(layout.names)
        sec = np.ascontiguousarray(mat[:, 4:8]).view(end + 'i4').reshape(-1).astype(np.int64)
        nsec = np.ascontiguousarray(mat[:, 8:12]).view(end + 'u4').reshape(-1).astype(np.int64)
        part: dict[str, NDArray[Any]] = {
            'seq': batch.seq[idx], 'log': batch.log[idx], 'pub': batch.pub[idx],
            'stamp': sec * 1_000_000_000 + nsec,
        }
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
            mat = _gather(batch.buf, batch.start[group], int(length))
            try:
                probe = _cursor(mat[0].tobytes())
                probe.i32()
                probe.u32()
            except ValueError as exc:
                msg = f'{self.topic}: message is not a valid Clock ({exc}); the bag is corrupt'
                raise BagError(msg) from None
            end = probe.pre
            kinds = mat[:, :4]
            if not (kinds == mat[0, :4]).all():
                stamps = np.array([decode_clock(row.tobytes()) for row in mat], dtype=np.int64)
            else:
                sec = np.ascontiguousarray(mat[:, 4:8]).view(end + 'i4').reshape(-1)
                nsec = np.ascontiguousarray(mat[:, 8:12]).view(end + 'u4').reshape(-1)
                stamps = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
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


def _string(buf: bytes | mmap.mmap, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    return bytes(buf[pos:pos + n]).decode('utf-8'), pos + n


def _string_map(buf: bytes | mmap.mmap, pos: int) -> dict[str, str]:
    (size,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + size
    out = {}
    while pos < end:
        key, pos = _string(buf, pos)
        out[key], pos = _string(buf, pos)
    return out


class _McapFile:
    """One MCAP file parsed for messages, channels and metadata records."""

    def __init__(self, path: Path, sink: _Sink, metadata: dict[str, dict[str, str]],
                 progress: Callable[[int, int], None] | None, done: int, total: int) -> None:
        self.path = path
        self.sink = sink
        self.metadata = metadata
        self.progress = progress
        self.done = done
        self.total = total
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        self.pending: list[bytes] = []
        self.pending_offsets: list[NDArray[np.int64]] = []
        self.pending_bytes = 0

    def fail(self, what: str) -> BagError:
        return BagError(f'Cannot read {str(self.path)!r}: {what}')

    def read(self) -> None:
        try:
            with self.path.open('rb') as stream:
                size = self.path.stat().st_size
                if size < 2 * len(_MAGIC):
                    raise self.fail(f'{size} bytes is too short for an MCAP file')
                with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as mm:
                    self._scan(mm, size)
        except OSError as exc:
            raise self.fail(str(exc)) from exc

    def _scan(self, mm: mmap.mmap, size: int) -> None:
        if mm[:8] != _MAGIC:
            raise self.fail('not an MCAP file (bad magic bytes)')
        if mm[size - 8:] != _MAGIC:
            raise self.fail(f'truncated: the file ({size} bytes) does not end with the MCAP '
                            'footer and magic bytes; the recording was interrupted or the file '
                            'was cut')
        pos = 8
        top_offsets: array[int] = array('q')
        ended = False
        while pos < size:
            if pos + 9 > size:
                break
            op, length = _REC.unpack_from(mm, pos)
            body = pos + 9
            if body + length > size:
                raise self.fail(f'truncated: a record (opcode 0x{op:02x}) at byte {pos} needs '
                                f'{length} bytes but the file ends at byte {size} (the recording '
                                'was interrupted or the file was cut)')
            if op == _OP_CHUNK:
                index, after = self._message_indexes(mm, body + length, size)
                self._chunk(mm, pos, body, length, index)
                pos = after
                continue
            if op == _OP_MESSAGE:
                top_offsets.append(pos)
            elif op == _OP_SCHEMA or op == _OP_CHANNEL:  # noqa: PLR1714
                self._definition(mm, op, body, body + length)
            elif op == _OP_METADATA:
                try:
                    name, at = _string(mm, body)
                    self.metadata[name] = _string_map(mm, at)
                except (struct.error, UnicodeDecodeError) as exc:
                    raise self.fail(f'corrupt metadata record at byte {pos}: {exc}') from None
            elif op in (_OP_DATA_END, _OP_FOOTER):
                ended = True
                break
            pos = body + length
        if not ended:
            raise self.fail(f'truncated: no DataEnd/Footer record before the end of the file '
                            f'(byte {size}); the recording was interrupted or the file was cut')
        self._flush()
        if top_offsets:  # an unchunked file: decode from a copy (the map closes after)
            buf = np.frombuffer(mm[:], dtype=np.uint8)
            batch = _batch_from_records(buf, np.frombuffer(top_offsets, dtype=np.int64),
                                        self.sink.seq)
            if (batch.length < 0).any() or int((batch.start + batch.length).max()) > size:
                raise self.fail('a message record overruns the file; the file is corrupt')
            self.sink.seq += len(top_offsets)
            self.sink.add(batch, self.channels)
        if self.progress is not None:
            self.progress(self.done + size, self.total)

    def _definition(self, buf: bytes | mmap.mmap, op: int, pos: int, end: int) -> None:
        try:
            if op == _OP_SCHEMA:
                (sid,) = _U16.unpack_from(buf, pos)
                self.schemas[sid], _ = _string(buf, pos + 2)
            else:
                cid, sid = struct.unpack_from('<HH', buf, pos)
                topic, at = _string(buf, pos + 4)
                encoding, at = _string(buf, at)
                msgtype = self.schemas.get(sid, '') if sid else ''
                if encoding != 'cdr':
                    msgtype = f'{msgtype} ({encoding})'  # never decoded as CDR
                self.channels[cid] = (topic, msgtype)
                self.sink.topic(topic, msgtype)
        except (struct.error, UnicodeDecodeError) as exc:
            raise self.fail(f'corrupt schema/channel record at byte {pos}: {exc}') from None
        if pos > end:
            raise self.fail(f'corrupt schema/channel record ending at byte {end}')

    @staticmethod
    def _message_indexes(mm: mmap.mmap, pos: int, size: int) -> tuple[list[bytes], int]:
        """The MessageIndex records that follow a chunk: their offset arrays, and where they end."""
        index = []
        while pos + 9 <= size:
            op, length = _REC.unpack_from(mm, pos)
            if op != _OP_MESSAGE_INDEX or pos + 9 + length > size or length < 6:
                break
            (nbytes,) = _U32.unpack_from(mm, pos + 11)
            if 6 + nbytes != length or nbytes % 16:
                return [], pos  # malformed index: scan the chunk instead
            index.append(mm[pos + 15:pos + 15 + nbytes])
            pos += 9 + length
        return index, pos

    def _chunk(self, mm: mmap.mmap, pos: int, body: int, length: int,
               index: list[bytes]) -> None:
        try:
            _, _, usize, crc, clen = _CHUNK_HEAD.unpack_from(mm, body)
            compression = bytes(mm[body + 32:body + 32 + clen]).decode('ascii')
            (dlen,) = _U64.unpack_from(mm, body + 32 + clen)
        except (struct.error, UnicodeDecodeError) as exc:
            raise self.fail(f'corrupt chunk header at byte {pos}: {exc}') from None
        start = body + 40 + clen
        if start + dlen > body + length:
            raise self.fail(f'corrupt chunk at byte {pos}: data exceeds the record')
        raw = mm[start:start + dlen]
        try:
            if compression == 'zstd':
                import zstandard  # noqa: PLC0415 - only when needed

                data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=usize)
            elif compression == 'lz4':
                import lz4.frame  # noqa: PLC0415 - only when needed

                data = lz4.frame.decompress(raw)
            elif compression == '':
                data = raw
            else:
                raise self.fail(f'chunk at byte {pos} uses unknown compression {compression!r}')
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - zstd/lz4 raise their own error classes
            raise self.fail(f'chunk at byte {pos} does not decompress ({exc}); '
                            'the file is corrupt') from None
        if len(data) != usize:
            raise self.fail(f'chunk at byte {pos} holds {len(data)} bytes, its header says '
                            f'{usize}; the file is corrupt')
        if crc and zlib.crc32(data) != crc:
            raise self.fail(f'chunk at byte {pos} fails its CRC check; the file is corrupt')
        offsets = self._indexed_offsets(data, index, pos) if index else None
        if offsets is None:
            offsets = self._scan_chunk(data, 0, usize, pos, messages=True)
        self.pending.append(data)
        self.pending_offsets.append(offsets + self.pending_bytes)
        self.pending_bytes += usize
        if self.pending_bytes >= _BATCH_BYTES:
            self._flush()
            if self.progress is not None:
                self.progress(self.done + body + length, self.total)

    def _scan_chunk(self, data: bytes, at: int, end: int, pos: int, *,
                    messages: bool) -> NDArray[np.int64] | None:
        """Scan the records of ``data[at:end]``: schemas and channels are registered.

        Returns the Message record offsets, or ``None`` if ``messages`` is false and a Message
        record is met (the chunk's index is then incomplete).
        """
        offsets: array[int] = array('q')
        append = offsets.append
        unpack = _REC.unpack_from
        while at < end:
            if at + 9 > end:
                raise self.fail(f'chunk at byte {pos}: a record header is cut at chunk byte {at}')
            op, rlen = unpack(data, at)
            if op == _OP_MESSAGE:
                if not messages:
                    return None
                append(at)
            elif op == _OP_SCHEMA or op == _OP_CHANNEL:  # noqa: PLR1714
                self._definition(data, op, at + 9, at + 9 + rlen)
            at += 9 + rlen
        if at != end:
            raise self.fail(f'chunk at byte {pos}: its last record overruns the chunk; '
                            'the file is corrupt')
        return np.frombuffer(offsets, dtype=np.int64) if offsets else np.zeros(0, np.int64)

    def _indexed_offsets(self, data: bytes, index: list[bytes],
                         pos: int) -> NDArray[np.int64] | None:
        """Message offsets of a chunk from its MessageIndex records (vectorised).

        The index is trusted only if it tiles the chunk: every offset points at a Message record,
        and the bytes between messages are whole non-message records (schemas, channels), which
        are scanned. Otherwise ``None`` (the caller scans the whole chunk).
        """
        size = len(data)
        pairs = [np.frombuffer(raw, dtype='<u8').reshape(-1, 2)[:, 1] for raw in index]
        offs = np.sort(np.concatenate(pairs)).astype(np.int64) if pairs else np.zeros(0, np.int64)
        if len(offs) == 0 or offs[0] < 0 or int(offs[-1]) + _MSG_HEAD > size:
            return None
        buf = np.frombuffer(data, dtype=np.uint8)
        if (buf[offs] != _OP_MESSAGE).any() or (np.diff(offs) <= 0).any():
            return None
        ends = offs + 9 + _field(buf, offs + 1, '<u8').astype(np.int64)
        starts = np.concatenate(([0], ends))
        stops = np.concatenate((offs, [size]))
        if (starts > stops).any():
            return None
        for gap in np.flatnonzero(starts != stops).tolist():
            if self._scan_chunk(data, int(starts[gap]), int(stops[gap]), pos,
                                messages=False) is None:
                return None
        return offs

    def _flush(self) -> None:
        if not self.pending:
            return
        buf = np.frombuffer(b''.join(self.pending) if len(self.pending) > 1 else self.pending[0],
                            dtype=np.uint8)
        offsets = np.concatenate(self.pending_offsets)
        self.pending.clear()
        self.pending_offsets.clear()
        self.pending_bytes = 0
        if len(offsets) == 0:
            return
        if int(offsets.max()) + _MSG_HEAD > len(buf):
            raise self.fail('a message record is shorter than its header; the file is corrupt')
        batch = _batch_from_records(buf, offsets, self.sink.seq)
        if (batch.length < 0).any() or int((batch.start + batch.length).max()) > len(buf):
            raise self.fail('a message record overruns its chunk; the file is corrupt')
        self.sink.seq += len(offsets)
        self.sink.add(batch, self.channels)


# ---------------------------------------------------------------------------------- bag layout


def _bag_layout(path: Path) -> tuple[str, list[Path]]:
    """The storage of a bag and its files: ('mcap', files) or ('rosbags', [bag dir])."""
    if path.is_file():
        if path.suffix == '.mcap':
            return 'mcap', [path]
        with path.open('rb') as stream:
            if stream.read(8) == _MAGIC:
                return 'mcap', [path]
        msg = f'Bag {str(path)!r} is a file but not an MCAP file; pass the bag directory.'
        raise BagError(msg)
    if not path.is_dir():
        msg = f'Bag {str(path)!r} does not exist.'
        raise BagError(msg)
    metapath = path / 'metadata.yaml'
    if not metapath.is_file():
        files = sorted(path.glob('*.mcap'))
        if not files:
            msg = f'Bag {str(path)!r} holds no metadata.yaml and no MCAP file.'
            raise BagError(msg)
        return 'mcap', files
    try:
        loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # the C loader is 20x faster
        text = metapath.read_text(encoding='utf-8')
        info = yaml.load(text, Loader=loader)['rosbag2_bagfile_information']  # noqa: S506
        storage = str(info.get('storage_identifier', 'mcap'))
        compression = str(info.get('compression_mode') or '')
        names = [path / Path(str(n)).name for n in info['relative_file_paths']]
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
        msg = f'Cannot read {str(metapath)!r}: {exc}'
        raise BagError(msg) from exc
    if storage == 'mcap' and compression in ('', 'none', 'NONE'):
        if missing := [str(f) for f in names if not f.is_file()]:
            msg = f'Bag {str(path)!r}: files listed in metadata.yaml are missing: {missing}'
            raise BagError(msg)
        if not names:
            msg = f'Bag {str(path)!r} lists no storage file in metadata.yaml.'
            raise BagError(msg)
        return 'mcap', names
    return storage, [path]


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
    storage, files = _bag_layout(path)
    sink = _Sink(topics)
    metadata: dict[str, dict[str, str]] = {}
    if storage == 'mcap':
        sizes = [f.stat().st_size for f in files]
        total = sum(sizes)
        done = 0
        for file, size in zip(files, sizes):
            _McapFile(file, sink, metadata, progress, done, total).read()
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
                velocity=data['velocity'].reshape(-1, n), effort=data['effort'].reshape(-1, n))
        elif acc.msgtype == CLOCK:
            data = acc.ordered()
            if data and (clock is None or topic == '/clock'):
                clock = ClockSeries(data['stamp'], data['log'], data['pub'])
        else:
            raw_diag.extend((*d, topic) for d in acc.diag)
    raw_diag.sort(key=lambda d: (d[1], d[0]))
    plant: dict[str, str] = {}
    for seq, log, _pub, data, topic in raw_diag:
        try:
            stamp, statuses = decode_diagnostic_array(data)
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

