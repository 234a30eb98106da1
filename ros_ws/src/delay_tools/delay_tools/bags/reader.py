"""The one MCAP reader: ROS-free reading of the bags :mod:`delay_tools.bags.writer` writes.

Records, chunks, compression and CRCs go through the ``mcap`` library (``make_reader`` for
messages, metadata and counts; its ``StreamReader`` for :func:`read_blocks`). Messages come back
as raw CDR bytes, to be decoded by the caller (:mod:`delay_tools.bags.cdr`, rosbags' typestore
``deserialize_cdr`` or ``mcap_ros2``).

:func:`read_blocks` is the fast path of :func:`delay_tools.bags.signals.load_signals`: chunks are
found and read by the library (summary chunk index, else its StreamReader), decompressed and
CRC-checked by its ``get_chunk_data_stream``; the messages of whole chunks are then handed out as
numpy arrays (data offsets, lengths, channel ids, times) instead of one Python object per
message. Measured with ``python -m delay_tools.bench.analysis --ticks 20000 --repeats 3``
(100 001 messages, zstd; medians): the former hand-written MCAP parser read the bag in 0.047 s
(0.062 s read + analysed, 1.60 M msg/s); :func:`read_blocks` reads it in 0.068 s (0.084 s,
1.19 M msg/s; 1.35x), while the library's per-message ``iter_messages(log_time_order=True)``
alone takes 0.69 s (15x). Run interleaved with the old code on a busy machine (medians of 5):
0.085-0.128 s before, 0.091-0.135 s after. So the per-chunk arrays are kept, here only.
"""

from __future__ import annotations

import heapq
import struct
from array import array
from io import BytesIO
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, NamedTuple

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, get_chunk_data_stream
from numpy.lib.stride_tricks import sliding_window_view

from delay_plant.config_yaml import load_yaml_file
from delay_tools.bags.writer import MANIFEST_NAME
from delay_tools.errors import BagError

if TYPE_CHECKING:
    import os
    from collections.abc import Collection, Iterator

    from mcap.reader import McapReader
    from mcap.records import McapRecord
    from mcap.summary import Summary
    from numpy.typing import NDArray

__all__ = [
    'BATCH_BYTES',
    'MAGIC',
    'MessageBlock',
    'RawMessage',
    'bag_layout',
    'gather_rows',
    'iter_records',
    'mcap_files',
    'read_manifest',
    'read_messages',
    'read_blocks',
    'read_metadata_records',
    'topic_counts',
    'topic_types',
]


#: The 8 magic bytes that start and end an MCAP file.
MAGIC = b'\x89MCAP0\r\n'

# What the mcap library raises on a truncated or corrupt file (it does not wrap all of them).
_READ_ERRORS: tuple[type[Exception], ...] = (
    McapError,
    EOFError,
    ValueError,
    KeyError,
    struct.error,
    OSError,
    RuntimeError,  # lz4 frame errors
    zstandard.ZstdError,
)


class RawMessage(NamedTuple):
    """One recorded message, still CDR-encoded."""

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def mcap_files(path: str | os.PathLike[str]) -> list[Path]:
    """List the MCAP storage files of a bag.

    Args:
        path: A bag directory, or one ``.mcap`` file.

    Returns:
        The files in bag order: those named in ``metadata.yaml`` ``relative_file_paths`` when it
        exists, else every ``*.mcap`` in the directory sorted by name.

    Raises:
        BagError: The path does not exist, holds no MCAP file, or a listed file is missing.

    """
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        msg = f'Bag {str(path)!r} does not exist.'
        raise BagError(msg)
    metapath = path / 'metadata.yaml'
    if metapath.is_file():
        files = _bag_info(metapath)[1]
        if missing := [str(f) for f in files if not f.is_file()]:
            msg = f'Bag {str(path)!r}: files listed in metadata.yaml are missing: {missing}'
            raise BagError(msg)
    else:
        files = sorted(path.glob('*.mcap'))
    if not files:
        msg = f'Bag {str(path)!r} holds no MCAP file.'
        raise BagError(msg)
    return files


def _bag_info(metapath: Path) -> tuple[dict[str, Any], list[Path]]:
    """The ``rosbag2_bagfile_information`` of a ``metadata.yaml`` and its storage files' paths."""
    # bounded size, UTF-8, no aliases (the C loader when the text has no anchor: 20x faster)
    doc = load_yaml_file(metapath, error=BagError, what='bag metadata')
    try:
        info = doc['rosbag2_bagfile_information']
        names = [metapath.parent / Path(str(n)).name for n in info['relative_file_paths']]
    except (KeyError, TypeError, AttributeError) as exc:
        msg = f'Cannot read relative_file_paths from {str(metapath)!r}: {exc}'
        raise BagError(msg) from exc
    return info, names


def bag_layout(path: str | os.PathLike[str]) -> tuple[str, list[Path]]:
    """The storage of a bag and its files.

    Args:
        path: A bag directory, or one MCAP file (named ``*.mcap`` or starting with the magic).

    Returns:
        ``('mcap', files)`` for uncompressed MCAP storage (files in bag order), else
        ``(storage_identifier, [bag directory])`` for a bag to read with rosbags (sqlite3, or
        file-compressed MCAP).

    Raises:
        BagError: The path does not exist, is a file but not MCAP, or lists missing files.

    """
    path = Path(path)
    if path.is_file():
        if path.suffix == '.mcap':
            return 'mcap', [path]
        with path.open('rb') as stream:
            if stream.read(8) == MAGIC:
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
    info, names = _bag_info(metapath)
    storage = str(info.get('storage_identifier', 'mcap'))
    compression = str(info.get('compression_mode') or '')
    if storage == 'mcap' and compression in ('', 'none', 'NONE'):
        if missing := [str(f) for f in names if not f.is_file()]:
            msg = f'Bag {str(path)!r}: files listed in metadata.yaml are missing: {missing}'
            raise BagError(msg)
        if not names:
            msg = f'Bag {str(path)!r} lists no storage file in metadata.yaml.'
            raise BagError(msg)
        return 'mcap', names
    return storage, [path]


def _open(file: Path) -> tuple[McapReader, object]:
    """Open one MCAP file for reading; returns the reader and the stream to close."""
    try:
        stream = file.open('rb')
    except OSError as exc:
        msg = f'Cannot open {str(file)!r}: {exc}'
        raise BagError(msg) from exc
    return make_reader(stream), stream


def _file_messages(file: Path, topics: Collection[str] | None) -> Iterator[RawMessage]:
    """Yield the messages of one MCAP file in log-time order."""
    reader, stream = _open(file)
    try:
        for schema, channel, message in reader.iter_messages(
            topics=list(topics) if topics is not None else None, log_time_order=True
        ):
            yield RawMessage(
                channel.topic,
                schema.name if schema is not None else '',
                message.log_time,
                message.publish_time,
                message.data,
            )
    except _READ_ERRORS as exc:
        msg = f'Cannot read messages of {str(file)!r} (truncated or corrupt?): {exc!r}'
        raise BagError(msg) from exc
    finally:
        stream.close()  # type: ignore[attr-defined]


def read_messages(
    path: str | os.PathLike[str],
    *,
    topics: Collection[str] | None = None,
) -> Iterator[RawMessage]:
    """Iterate over the messages of a bag in log-time order.

    Args:
        path: A bag directory, or one ``.mcap`` file.
        topics: Only these topics (default: all).

    Yields:
        ``(topic, msgtype, log_time_ns, publish_time_ns, cdr_bytes)`` as :class:`RawMessage`;
        messages with equal log time keep their file order.

    Raises:
        BagError: The bag is missing, truncated or corrupt.

    """
    files = mcap_files(path)
    if len(files) == 1:
        yield from _file_messages(files[0], topics)
        return
    yield from heapq.merge(
        *(_file_messages(f, topics) for f in files), key=lambda m: m.log_time_ns
    )


def iter_records(stream: BinaryIO) -> Iterator[McapRecord]:
    """Every record of one MCAP stream in file order, chunks opened (the library's StreamReader).

    Chunk and data-section CRCs are checked. Used on files cut short
    (:func:`delay_tools.bags.recover.recover`): the records before the first incomplete or corrupt
    one come out, then the library's own error is raised (``EndOfFile``, a CRC, zstd or lz4
    error, ...), not wrapped.

    Args:
        stream: An MCAP file opened for binary reading, at its start.

    Yields:
        The library's records (``Schema``, ``Channel``, ``Message``, ``Metadata``, ...).
    """
    yield from StreamReader(stream, validate_crcs=True).records


def read_metadata_records(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """Read every MCAP metadata record of a bag, by name (a later file wins on a repeated name).

    Args:
        path: A bag directory, or one ``.mcap`` file.

    Returns:
        Record name -> its key/value mapping (includes rosbag2's own ``rosbag2`` record).

    Raises:
        BagError: The bag is missing or corrupt.

    """
    records: dict[str, dict[str, str]] = {}
    for file in mcap_files(path):
        reader, stream = _open(file)
        try:
            for record in reader.iter_metadata():
                records[record.name] = dict(record.metadata)
        except _READ_ERRORS as exc:
            msg = f'Cannot read metadata records of {str(file)!r}: {exc!r}'
            raise BagError(msg) from exc
        finally:
            stream.close()  # type: ignore[attr-defined]
    return records


def read_manifest(path: str | os.PathLike[str]) -> dict[str, str] | None:
    """Read the run manifest (the ``delay_loop_manifest`` MCAP metadata record).

    Args:
        path: A bag directory, or one ``.mcap`` file.

    Returns:
        The manifest's key/value mapping, or ``None`` when the bag has none.

    Raises:
        BagError: The bag is missing or corrupt.

    """
    return read_metadata_records(path).get(MANIFEST_NAME)


def _summary_counts(file: Path) -> tuple[dict[str, int], dict[str, str]]:
    """Per-topic message counts and types of one MCAP file (summary, else a full scan)."""
    reader, stream = _open(file)
    counts: dict[str, int] = {}
    types: dict[str, str] = {}
    try:
        summary = reader.get_summary()
        if summary is not None and summary.statistics is not None:
            for cid, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                types[channel.topic] = schema.name if schema is not None else ''
                counts[channel.topic] = counts.get(channel.topic, 0) + (
                    summary.statistics.channel_message_counts.get(cid, 0)
                )
            return counts, types
    except _READ_ERRORS:
        pass  # no usable summary: count by scanning below
    finally:
        stream.close()  # type: ignore[attr-defined]
    for msg in _file_messages(file, None):
        counts[msg.topic] = counts.get(msg.topic, 0) + 1
        types[msg.topic] = msg.msgtype
    return counts, types


def topic_counts(path: str | os.PathLike[str]) -> dict[str, int]:
    """Count the messages per topic in a bag, from the MCAP files themselves.

    Topics that have a channel but no message count 0.

    Args:
        path: A bag directory, or one ``.mcap`` file.

    Returns:
        Topic -> number of messages.

    Raises:
        BagError: The bag is missing or corrupt.

    """
    total: dict[str, int] = {}
    for file in mcap_files(path):
        counts, _ = _summary_counts(file)
        for topic, n in counts.items():
            total[topic] = total.get(topic, 0) + n
    return total


def topic_types(path: str | os.PathLike[str]) -> dict[str, str]:
    """Message type per topic of a bag, from the MCAP schemas.

    Args:
        path: A bag directory, or one ``.mcap`` file.

    Returns:
        Topic -> message type such as ``sensor_msgs/msg/JointState``.

    Raises:
        BagError: The bag is missing or corrupt.

    """
    types: dict[str, str] = {}
    for file in mcap_files(path):
        types.update(_summary_counts(file)[1])
    return types


# ---------------------------------------------------------------------------------- blocks

#: Decompressed chunk bytes gathered into one :class:`MessageBlock` (default of read_blocks).
BATCH_BYTES = 8 << 20
_REC = struct.Struct('<BQ')  # opcode, record length
# Message record: opcode 1 + length 8 + channel 2 + sequence 4 + log time 8 + publish time 8.
_MSG_HEAD = 31


class MessageBlock(NamedTuple):
    """The messages of one or more chunks as arrays, in file order.

    ``buf`` (B,) uint8 holds the decompressed bytes; message ``i`` is
    ``buf[start[i] : start[i] + length[i]]`` (CDR), on channel ``channel_id[i]``, logged at
    ``log_time_ns[i]`` and published at ``publish_time_ns[i]`` (all (M,) int64);
    ``bytes_read``: bytes of the file read when the block was handed out.
    """

    buf: NDArray[np.uint8]
    start: NDArray[np.int64]
    length: NDArray[np.int64]
    channel_id: NDArray[np.int64]
    log_time_ns: NDArray[np.int64]
    publish_time_ns: NDArray[np.int64]
    bytes_read: int


def gather_rows(buf: NDArray[np.uint8], start: NDArray[np.int64],
                width: int) -> NDArray[np.uint8]:
    """Bytes ``buf[start[i] : start[i] + width]`` of every i as an (M, width) uint8 matrix."""
    if width == 0 or len(start) == 0 or len(buf) < width:
        return np.zeros((len(start), width), dtype=np.uint8)
    # Rows of a zero-copy sliding window: numpy copies each row with one memcpy (about 10x
    # faster than an element-wise (M, width) fancy index).
    return sliding_window_view(buf, width)[start.astype(np.intp)]


def _column(rows: NDArray[np.uint8], at: int, dtype: str) -> NDArray[np.int64]:
    """A little-endian integer field at byte ``at`` of every row, as (M,) int64."""
    width = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, at:at + width]).view(dtype).reshape(-1).astype(np.int64)


class _Pending:
    """Chunks (and unchunked messages) waiting to be handed out as one block."""

    def __init__(self, file: Path) -> None:
        self.file = file
        self.datas: list[bytes] = []
        self.offsets: list[NDArray[np.int64]] = []
        self.loose: list[Message] = []
        self.nbytes = 0

    def add_chunk(self, data: bytes, offsets: NDArray[np.int64]) -> None:
        self.flush_loose()
        self.datas.append(data)
        self.offsets.append(offsets + self.nbytes)
        self.nbytes += len(data)

    def add_message(self, message: Message) -> None:
        self.loose.append(message)

    def flush_loose(self) -> None:
        """Re-frame unchunked messages as Message records so that one code path reads both."""
        if not self.loose:
            return
        raw = b''.join(
            _REC.pack(Opcode.MESSAGE, _MSG_HEAD - 9 + len(m.data))
            + struct.pack('<HIQQ', m.channel_id, m.sequence, m.log_time, m.publish_time) + m.data
            for m in self.loose)
        sizes = np.array([_MSG_HEAD + len(m.data) for m in self.loose], dtype=np.int64)
        self.loose.clear()
        self.datas.append(raw)
        self.offsets.append(np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64)
                            + self.nbytes)
        self.nbytes += len(raw)

    def flush(self, bytes_read: int) -> MessageBlock | None:
        self.flush_loose()
        if not self.datas:
            return None
        buf = np.frombuffer(b''.join(self.datas) if len(self.datas) > 1 else self.datas[0],
                            dtype=np.uint8)
        offsets = np.concatenate(self.offsets)
        self.datas.clear()
        self.offsets.clear()
        self.nbytes = 0
        if len(offsets) == 0:
            return None
        rows = gather_rows(buf, offsets, _MSG_HEAD)
        length = _column(rows, 1, '<u8') - (_MSG_HEAD - 9)
        start = offsets + _MSG_HEAD
        if (length < 0).any() or int((start + length).max()) > len(buf):
            msg = f'Cannot read {str(self.file)!r}: a message record overruns its chunk; ' \
                'the file is corrupt'
            raise BagError(msg)
        return MessageBlock(buf, start, length, _column(rows, 9, '<u2'), _column(rows, 15, '<u8'),
                            _column(rows, 23, '<u8'), bytes_read)


def _check_whole(file: Path) -> int:
    """The size of an MCAP file that starts and ends with the magic bytes (else BagError)."""
    try:
        size = file.stat().st_size
        with file.open('rb') as stream:
            head = stream.read(len(MAGIC))
            stream.seek(max(size - len(MAGIC), 0))
            tail = stream.read(len(MAGIC))
    except OSError as exc:
        msg = f'Cannot read {str(file)!r}: {exc}'
        raise BagError(msg) from exc
    if size < 2 * len(MAGIC):
        msg = f'Cannot read {str(file)!r}: {size} bytes is too short for an MCAP file'
        raise BagError(msg)
    if head != MAGIC:
        msg = f'Cannot read {str(file)!r}: not an MCAP file (bad magic bytes)'
        raise BagError(msg)
    if tail != MAGIC:
        msg = (f'Cannot read {str(file)!r}: truncated: the file ({size} bytes) does not end with '
               'the MCAP footer and magic bytes; the recording was interrupted or the file was '
               'cut')
        raise BagError(msg)
    return size


def _chunk_records(file: Path, chunk: Chunk) -> tuple[bytes, NDArray[np.int64],
                                                     list[Schema | Channel]]:
    """Decompress a chunk (CRC checked); its bytes, Message record offsets, schemas/channels."""
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(size)
    except CRCValidationError as exc:
        msg = f'Cannot read {str(file)!r}: a chunk fails its CRC check ({exc}); corrupt file'
        raise BagError(msg) from None
    except Exception as exc:  # noqa: BLE001 - zstd/lz4 raise their own error classes
        msg = (f'Cannot read {str(file)!r}: a chunk does not decompress ({exc!r}); the file is '
               'corrupt')
        raise BagError(msg) from None
    offsets: array[int] = array('q')
    definitions: list[Schema | Channel] = []
    at, end = 0, len(data)
    try:
        while at < end:
            op, length = _REC.unpack_from(data, at)
            if op == Opcode.MESSAGE:
                offsets.append(at)
            elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
                record = ReadDataStream(BytesIO(data[at + 9:at + 9 + length]))
                definitions.append(Schema.read(record) if op == Opcode.SCHEMA
                                   else Channel.read(record))
            at += 9 + length
    except _READ_ERRORS as exc:
        msg = f'Cannot read {str(file)!r}: a corrupt record in a chunk ({exc!r}); corrupt file'
        raise BagError(msg) from None
    if at != end:
        msg = (f'Cannot read {str(file)!r}: a chunk\'s last record overruns the chunk; the file '
               'is corrupt')
        raise BagError(msg)
    return data, np.frombuffer(offsets, dtype=np.int64).copy(), definitions


def read_blocks(file: Path, *, batch_bytes: int = BATCH_BYTES,
                ) -> Iterator[Schema | Channel | Metadata | MessageBlock]:
    """Read one complete MCAP file as its definitions and blocks of messages, in file order.

    Args:
        file: An MCAP file that is complete (ends with its footer; see
            :mod:`delay_tools.bags.recover` for files cut short).
        batch_bytes: Decompressed bytes gathered per :class:`MessageBlock`.

    Yields:
        The library's ``Schema``, ``Channel`` and ``Metadata`` records, and
        :class:`MessageBlock` s; a channel always comes before the block of its messages.

    Raises:
        BagError: Not an MCAP file, truncated, a chunk that fails its CRC or does not
            decompress, or any other corrupt record.

    """
    size = _check_whole(file)
    try:
        stream = file.open('rb')
    except OSError as exc:
        msg = f'Cannot read {str(file)!r}: {exc}'
        raise BagError(msg) from exc
    with stream:
        try:
            summary = make_reader(stream).get_summary()
        except _READ_ERRORS:
            summary = None  # no usable summary: read the file from the start
        if summary is not None and summary.chunk_indexes:
            yield from _indexed_blocks(file, stream, summary, batch_bytes, size)
        else:
            stream.seek(0)
            yield from _streamed_blocks(file, stream, batch_bytes, size)


def _indexed_blocks(file: Path, stream: BinaryIO, summary: Summary, batch_bytes: int,
                    size: int) -> Iterator[Schema | Channel | Metadata | MessageBlock]:
    """read_blocks through the summary: chunks found by their index, read where they are."""
    yield from summary.schemas.values()
    yield from summary.channels.values()
    try:
        metadata = list(make_reader(stream).iter_metadata())
    except _READ_ERRORS as exc:
        msg = f'Cannot read metadata records of {str(file)!r}: {exc!r}'
        raise BagError(msg) from exc
    yield from metadata
    pending = _Pending(file)
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        try:
            stream.seek(index.chunk_start_offset + 9)  # opcode and record length
            chunk = Chunk.read(ReadDataStream(stream))
        except _READ_ERRORS as exc:
            msg = f'Cannot read {str(file)!r}: corrupt chunk at byte ' \
                f'{index.chunk_start_offset} ({exc!r}); the file is corrupt'
            raise BagError(msg) from None
        data, offsets, definitions = _chunk_records(file, chunk)
        yield from definitions
        pending.add_chunk(data, offsets)
        if pending.nbytes >= batch_bytes and (block := pending.flush(
                index.chunk_start_offset + index.chunk_length)):
            yield block
    if block := pending.flush(size):
        yield block


def _streamed_blocks(file: Path, stream: BinaryIO, batch_bytes: int,
                     size: int) -> Iterator[Schema | Channel | Metadata | MessageBlock]:
    """read_blocks record by record (files without a chunk index)."""
    pending = _Pending(file)
    records = StreamReader(stream, emit_chunks=True, validate_crcs=True).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            break
        except CRCValidationError as exc:
            msg = f'Cannot read {str(file)!r}: {exc}; the file is corrupt'
            raise BagError(msg) from None
        except _READ_ERRORS as exc:
            msg = f'Cannot read {str(file)!r} (truncated or corrupt?): {exc!r}'
            raise BagError(msg) from None
        if isinstance(record, Chunk):
            data, offsets, definitions = _chunk_records(file, record)
            yield from definitions
            pending.add_chunk(data, offsets)
            if pending.nbytes >= batch_bytes and (block := pending.flush(stream.tell())):
                yield block
        elif isinstance(record, Message):
            pending.add_message(record)
        elif isinstance(record, (Schema, Channel, Metadata)):
            yield record
    if block := pending.flush(size):
        yield block
