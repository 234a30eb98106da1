"""The one CDR codec of the tools: header stamps, the loop's message decoders and encoders.

CDR as ROS 2 writes it (XCDR1): a 4-byte encapsulation header ``00 0k`` (``k`` odd: little
endian, even: big endian), then the payload, every field aligned to its size *relative to the
payload start* (byte 4). The byte order and the alignment are handled here once, by
:class:`CdrReader` (decoding) and :class:`CdrWriter` (little-endian encoding); everything else in
the tools (the relay's and recorder's stamp reading, :mod:`delay_tools.bags.signals`'s vectorised
JointState decoding, the benchmark's synthetic bags) calls these functions.

The decoders are checked against rosbags' ``deserialize_cdr`` and the encoder against its
``serialize_cdr`` by the tests.
"""

from __future__ import annotations

import importlib
import struct
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from delay_plant.timebase import NS_PER_S
from delay_tools.errors import RelayError

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

__all__ = [
    'CdrReader',
    'CdrWriter',
    'JointStateLayout',
    'byte_order',
    'clock_cdr',
    'decode_clock',
    'decode_diagnostic_array',
    'decode_joint_state',
    'diagnostic_array_cdr',
    'has_header_first',
    'header_stamp_ns',
    'import_message_type',
    'joint_state_cdr',
    'joint_state_layout',
]

#: Bytes of the encapsulation header before the payload.
HEADER_BYTES = 4
#: Offset of ``header.stamp`` (int32 sec, uint32 nanosec) in a message that starts with a Header.
STAMP_OFFSET = 4


def byte_order(buf: bytes | memoryview, start: int = 0) -> str:
    """The byte order of the CDR buffer at ``buf[start:]``: ``'<'`` (little) or ``'>'`` (big).

    Raises:
        ValueError: ``buf`` has fewer than 4 bytes after ``start`` or an unknown encapsulation.
    """
    if len(buf) - start < HEADER_BYTES:
        msg = f'CDR buffer of {len(buf) - start} bytes has no encapsulation header'
        raise ValueError(msg)
    kind = buf[start + 1]
    if buf[start] != 0 or kind not in (0, 1, 2, 3):
        msg = f'unknown CDR encapsulation 0x{buf[start]:02x}{kind:02x}'
        raise ValueError(msg)
    return '<' if kind & 1 else '>'


def header_stamp_ns(cdr: bytes | memoryview) -> int:
    """header.stamp in ns of a CDR-serialised message whose first field is std_msgs/Header.

    Raises:
        RelayError: if the buffer is too short or has an unknown encapsulation.
    """
    if len(cdr) < 12:
        raise RelayError(f'CDR buffer of {len(cdr)} bytes is too short for a header stamp')
    try:
        order = byte_order(cdr)
    except ValueError as exc:
        raise RelayError(str(exc)) from None
    sec, nanosec = struct.unpack_from(order + 'iI', cdr, STAMP_OFFSET)
    return sec * NS_PER_S + nanosec


# ---------------------------------------------------------------------------------- decoding


class CdrReader:
    """A cursor over one CDR buffer ``buf[start:end]`` (XCDR1, either byte order).

    Attributes:
        order: ``'<'`` or ``'>'``; ``origin``: the payload start (alignment origin);
        ``pos``: the next byte to read.
    """

    __slots__ = ('buf', 'end', 'order', 'origin', 'pos')

    def __init__(self, buf: bytes | memoryview, start: int = 0, end: int | None = None) -> None:
        self.buf = buf
        self.end = len(buf) if end is None else end
        if self.end - start < HEADER_BYTES:
            msg = f'CDR buffer of {self.end - start} bytes has no encapsulation header'
            raise ValueError(msg)
        self.order = byte_order(buf, start)
        self.origin = start + HEADER_BYTES
        self.pos = start + HEADER_BYTES

    def aligned(self, align: int) -> int:
        """The position of the next field of this alignment (padding skipped), bytes."""
        return self.pos + (-(self.pos - self.origin)) % align

    def take(self, size: int, align: int) -> int:
        """Reserve ``size`` bytes aligned to ``align``; returns their offset in ``buf``.

        Raises:
            ValueError: The buffer ends before the field does.
        """
        at = self.aligned(align)
        if at + size > self.end:
            msg = f'CDR buffer ends at byte {self.end}, a field needs {at + size}'
            raise ValueError(msg)
        self.pos = at + size
        return at

    def u8(self) -> int:
        """One octet."""
        return self.buf[self.take(1, 1)]

    def u32(self) -> int:
        """One uint32."""
        return int(struct.unpack_from(self.order + 'I', self.buf, self.take(4, 4))[0])

    def i32(self) -> int:
        """One int32."""
        return int(struct.unpack_from(self.order + 'i', self.buf, self.take(4, 4))[0])

    def stamp_ns(self) -> int:
        """A ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec) as ns."""
        sec = self.i32()
        return sec * NS_PER_S + self.u32()

    def string(self) -> str:
        """A NUL-terminated UTF-8 string with its uint32 length (which counts the NUL).

        Raises:
            ValueError: The string is cut or not NUL-terminated.
        """
        n = self.u32()
        if n == 0:
            return ''
        at = self.take(n, 1)
        raw = bytes(self.buf[at:at + n])
        if raw[-1:] != b'\x00':
            msg = f'CDR string at byte {at} is not NUL-terminated'
            raise ValueError(msg)
        return raw[:-1].decode('utf-8')

    def f64_array(self) -> tuple[int, int]:
        """Read a float64 sequence header; returns (offset of the data in ``buf``, count)."""
        n = self.u32()
        if n == 0:
            return self.pos, 0
        if n > self.end:
            msg = f'CDR sequence length {n} exceeds the buffer'
            raise ValueError(msg)
        return self.take(8 * n, 8), n


class JointStateLayout(NamedTuple):
    """Where the fields of one JointState CDR buffer are (offsets relative to its start, bytes).

    ``arrays``: (offset, count) of position, velocity, effort; ``skeleton``: the byte ranges
    (encapsulation, string and sequence lengths, joint names) that two buffers of the same length
    must share to have the same layout (stamps, frame_id characters and values may differ).
    """

    little: bool
    names: tuple[str, ...]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
    skeleton: tuple[tuple[int, int], ...]


def joint_state_layout(buf: bytes | memoryview, start: int = 0,
                       end: int | None = None) -> tuple[JointStateLayout, int, str]:
    """Parse one ``sensor_msgs/msg/JointState`` CDR buffer.

    Returns:
        Its layout, the header stamp (ns) and the frame id.

    Raises:
        ValueError: The buffer is too short or not a JointState.
    """
    cur = CdrReader(buf, start, end)
    skeleton: list[tuple[int, int]] = [(0, HEADER_BYTES)]
    stamp = cur.stamp_ns()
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
    layout = JointStateLayout(cur.order == '<', tuple(names), tuple(arrays),  # type: ignore[arg-type]
                              tuple(skeleton))
    return layout, stamp, frame


def decode_joint_state(data: bytes | memoryview) -> dict[str, Any]:
    """Decode one ``sensor_msgs/msg/JointState`` CDR buffer (either byte order).

    Returns:
        ``stamp_ns`` (int), ``frame_id`` (str), ``name`` (tuple of str) and ``position``,
        ``velocity``, ``effort`` (1-D float64 arrays, possibly empty).

    Raises:
        ValueError: The buffer is too short or not a JointState.

    """
    layout, stamp, frame = joint_state_layout(data)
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
    return CdrReader(data).stamp_ns()


def decode_diagnostic_array(data: bytes | memoryview) -> tuple[int, list[dict[str, Any]]]:
    """Decode one ``diagnostic_msgs/msg/DiagnosticArray`` CDR buffer.

    Returns:
        The header stamp (ns) and one dict per status: ``level`` (int), ``name``, ``message``,
        ``hardware_id`` (str) and ``values`` (dict str -> str, in message order).

    Raises:
        ValueError: The buffer is too short or not a DiagnosticArray.

    """
    cur = CdrReader(data)
    stamp = cur.stamp_ns()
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


# ---------------------------------------------------------------------------------- encoding


class CdrWriter:
    """Little-endian CDR (XCDR1) writer: alignment relative to the payload after 4 bytes."""

    def __init__(self) -> None:
        self.out = bytearray(b'\x00\x01\x00\x00')

    def align(self, n: int) -> None:
        """Pad with zeros to the next multiple of ``n`` bytes of the payload."""
        self.out += b'\x00' * ((-(len(self.out) - HEADER_BYTES)) % n)

    def u8(self, value: int) -> None:
        """One octet."""
        self.out += bytes([value])

    def u32(self, value: int) -> None:
        """One uint32."""
        self.align(4)
        self.out += struct.pack('<I', value)

    def string(self, text: str) -> None:
        """A UTF-8 string, NUL-terminated, with its length."""
        raw = text.encode() + b'\x00'
        self.u32(len(raw))
        self.out += raw

    def stamp(self, ns: int) -> None:
        """A ``builtin_interfaces/Time`` from ns."""
        self.align(4)
        self.out += struct.pack('<iI', ns // 1_000_000_000, ns % 1_000_000_000)

    def f64s(self, values: Iterable[float]) -> None:
        """A float64 sequence."""
        values = list(values)
        self.u32(len(values))
        if values:
            self.align(8)
            self.out += struct.pack(f'<{len(values)}d', *values)

    def data(self) -> bytes:
        """The buffer written so far."""
        return bytes(self.out)


def joint_state_cdr(stamp_ns: int, names: Sequence[str], position: Iterable[float],
                    velocity: Iterable[float], effort: Iterable[float],
                    frame_id: str = '') -> bytes:
    """A ``sensor_msgs/msg/JointState`` as little-endian CDR (the wire layout).

    Args:
        stamp_ns: header.stamp, ns.
        names: Joint names.
        position: rad (or m), any length (empty: field absent).
        velocity: rad/s, any length.
        effort: N m (or N), any length.
        frame_id: header.frame_id.
    """
    w = CdrWriter()
    w.stamp(stamp_ns)
    w.string(frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.f64s(position)
    w.f64s(velocity)
    w.f64s(effort)
    return w.data()


def clock_cdr(stamp_ns: int) -> bytes:
    """A ``rosgraph_msgs/msg/Clock`` (clock value ``stamp_ns``, ns) as little-endian CDR."""
    w = CdrWriter()
    w.stamp(stamp_ns)
    return w.data()


def diagnostic_array_cdr(
        stamp_ns: int, statuses: Iterable[tuple[int, str, str, str, Mapping[str, str]]]) -> bytes:
    """A ``diagnostic_msgs/msg/DiagnosticArray`` as little-endian CDR.

    Args:
        stamp_ns: header.stamp, ns.
        statuses: (level, name, message, hardware_id, {key: value}) tuples.
    """
    statuses = list(statuses)
    w = CdrWriter()
    w.stamp(stamp_ns)
    w.string('')
    w.u32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        w.u8(level)
        w.string(name)
        w.string(message)
        w.string(hardware_id)
        w.u32(len(values))
        for key, value in values.items():
            w.string(key)
            w.string(value)
    return w.data()


# ---------------------------------------------------------------------------------- ROS types


def import_message_type(name: str) -> Any:
    """The Python class of a ROS message type given as ``pkg/msg/Type`` (or ``pkg/Type``).

    Raises:
        RelayError: malformed name or no such type.
    """
    parts = name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise RelayError(f"message type must look like 'pkg/msg/Type', got {name!r}")
    try:
        module = importlib.import_module(f'{parts[0]}.msg')
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise RelayError(f'message type {name!r} is not installed') from None


def has_header_first(msg_class: Any) -> bool:
    """True if the message's first field is ``header`` of type std_msgs/Header."""
    fields = list(msg_class.get_fields_and_field_types().items())
    return bool(fields) and fields[0] == ('header', 'std_msgs/Header')
