"""Reading the few fields the tools need straight from CDR bytes (no deserialisation)."""

from __future__ import annotations

import importlib
import struct
from typing import Any

from delay_tools.errors import RelayError

_LE = struct.Struct('<iI')
_BE = struct.Struct('>iI')


def header_stamp_ns(cdr: bytes | memoryview) -> int:
    """header.stamp in ns of a CDR-serialised message whose first field is std_msgs/Header.

    Raises:
        RelayError: if the buffer is too short or has an unknown encapsulation.
    """
    if len(cdr) < 12:
        raise RelayError(f'CDR buffer of {len(cdr)} bytes is too short for a header stamp')
    kind = cdr[1]
    if kind in (0x01, 0x03):
        sec, nanosec = _LE.unpack_from(cdr, 4)
    elif kind in (0x00, 0x02):
        sec, nanosec = _BE.unpack_from(cdr, 4)
    else:
        raise RelayError(f'unknown CDR encapsulation 0x{cdr[0]:02x}{cdr[1]:02x}')
    return sec * 1_000_000_000 + nanosec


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
