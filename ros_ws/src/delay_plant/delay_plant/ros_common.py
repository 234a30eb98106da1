"""Small ROS helpers shared by every node of the project (QoS, stamps, environment defaults)."""

from __future__ import annotations

import os

from builtin_interfaces.msg import Time
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Default depth of the loop topics' history (messages), enough for bursts and late matching.
LOOP_QOS_DEPTH = 1000


def set_ros_environment_defaults() -> None:
    """Localhost-only discovery unless the user chose otherwise (call before ``rclpy.init``)."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def loop_qos(depth: int = LOOP_QOS_DEPTH, *, history: bool = True) -> QoSProfile:
    """QoS of every loop topic: reliable, transient-local, keep-last ``depth``.

    Transient-local lets a subscriber that matches a moment late (the recorder, say) still get the
    first samples; reliable + depth keeps bursts; lockstep bounds what is in flight. A subscriber
    that must not replay history when it (re)starts - the relay: a restarted relay would flood the
    controller with old samples - asks ``history=False`` (volatile; compatible with the
    transient-local publishers).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if history
                      else DurabilityPolicy.VOLATILE)


def steady_clock() -> RosClock:
    """A steady (wall) clock for polling timers: sim-time timers never fire before /clock runs."""
    return RosClock(clock_type=ClockType.STEADY_TIME)


def stamp_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def ns_from_stamp(stamp: Time) -> int:
    """Integer nanoseconds from builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def diagnostic_array(name: str, message: str, values: dict[str, object], *, level: bytes = b'\x00',
                     stamp_ns: int = 0) -> 'DiagnosticArray':
    """A one-status DiagnosticArray (level OK by default) with ``values`` as key/value strings."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id='sim')
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    diag = DiagnosticArray(status=[status])
    diag.header.stamp = stamp_from_ns(stamp_ns)
    return diag
