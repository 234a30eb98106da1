"""ROS-free reading of the bags that :mod:`delay_tools.bags.writer` writes (or any rosbag2 MCAP bag).

Uses the ``mcap`` library only; messages come back as raw CDR bytes, to be decoded by the caller
(rosbags' typestore ``deserialize_cdr`` or ``mcap_ros2``).
"""

from __future__ import annotations

import heapq
import struct
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import yaml
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader

from delay_tools.bags.writer import MANIFEST_NAME
from delay_tools.errors import BagError

if TYPE_CHECKING:
    import os
    from collections.abc import Collection, Iterator

    from mcap.reader import McapReader

__all__ = [
    'RawMessage',
    'mcap_files',
    'read_manifest',
    'read_messages',
    'read_metadata_records',
    'topic_counts',
    'topic_types',
]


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
        try:
            info = yaml.safe_load(metapath.read_text(encoding='utf-8'))
            names = info['rosbag2_bagfile_information']['relative_file_paths']
        except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
            msg = f'Cannot read relative_file_paths from {str(metapath)!r}: {exc}'
            raise BagError(msg) from exc
        files = [path / Path(str(name)).name for name in names]
        if missing := [str(f) for f in files if not f.is_file()]:
            msg = f'Bag {str(path)!r}: files listed in metadata.yaml are missing: {missing}'
            raise BagError(msg)
    else:
        files = sorted(path.glob('*.mcap'))
    if not files:
        msg = f'Bag {str(path)!r} holds no MCAP file.'
        raise BagError(msg)
    return files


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
