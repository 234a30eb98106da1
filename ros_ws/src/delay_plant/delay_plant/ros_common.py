"""The ROS helpers shared by every node of the project.

QoS of the loop topics, stamps <-> integer nanoseconds, the one-status diagnostics array, the
JointState joint-name check and reorder (plant commands and controller measurements), and
:func:`run_node`, the body of every node's ``main()`` (its executor strategy is
:mod:`delay_plant.spinning`'s).
"""

from __future__ import annotations

import gc
import os
import signal
import threading
from typing import Any, Callable, Mapping, Sequence, TypeVar

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .errors import JointStateError
from .spinning import spin_node_until
from .timebase import NS_PER_S

NodeT = TypeVar('NodeT', bound=Node)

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
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def ns_from_stamp(stamp: Time) -> int:
    """Integer nanoseconds from builtin_interfaces/Time."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def diagnostic_array(name: str, message: str, values: Mapping[str, object], *,
                     level: bytes = b'\x00', stamp_ns: int = 0) -> DiagnosticArray:
    """A one-status DiagnosticArray (level OK by default) with ``values`` as key/value strings."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id='sim')
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    diag = DiagnosticArray(status=[status])
    diag.header.stamp = stamp_from_ns(stamp_ns)
    return diag


def check_unique_names(names: Sequence[str], *, topic: str = '',
                       error: type[Exception] = JointStateError) -> None:
    """Refuse a JointState whose ``names`` repeat a joint.

    Args:
        names: the message's joint names, in message order.
        topic: prefix of the message ("<topic> has duplicate joint names [...]"); '' = none.
        error: the exception class raised (the caller's own, e.g. CommandError or LawError).

    Raises:
        error: "duplicate joint names [...]".
    """
    if len(set(names)) != len(names):
        raise error(f'{topic} has duplicate joint names {list(names)}' if topic
                    else f'duplicate joint names {list(names)}')


def reorder_to_joints(names: Sequence[str], joint_names: Sequence[str],
                      *columns: Sequence[float], topic: str = '',
                      error: type[Exception] = JointStateError) -> list[list[float]]:
    """Columns given in message order (``names``) put into the model's order (``joint_names``).

    Args:
        names: the message's joint names, in message order (already checked unique).
        joint_names: the model's joint names, length n.
        columns: per-joint values in ``names`` order (positions, velocities, efforts), length n.
        topic: prefix of the message ("<topic> names [...] do not match ..."); '' = "joint names".
        error: the exception class raised.

    Returns:
        One list per column, in ``joint_names`` order (the columns themselves when the order
        already matches).

    Raises:
        error: the names are not the model's joints ("... do not match the model's [...]").
    """
    names = list(names)
    joint_names = list(joint_names)
    values = [list(c) for c in columns]
    if names == joint_names:
        return values
    if sorted(names) != sorted(joint_names) or len(names) != len(joint_names):
        subject = f'{topic} names' if topic else 'joint names'
        raise error(f'{subject} {names} do not match the model\'s {joint_names}')
    order = [names.index(j) for j in joint_names]
    return [[c[i] for i in order] for c in values]


def spin_node(node: Node) -> int:
    """Spin ``node`` until shutdown with the process's executor strategy; exit code 0.

    The strategy (``$DELAY_LOOP_EXECUTOR``, default ``events``) is :mod:`delay_plant.spinning`'s.
    """
    spin_node_until(node, lambda: False)
    return 0


def run_node(name: str, build: Callable[[], NodeT], run: Callable[[NodeT], int] = spin_node, *,
             args: Sequence[str] | None = None,
             refuse: tuple[type[BaseException], ...] = (),
             refuse_while_running: bool = True, interrupted: int = 0,
             finish: Callable[[NodeT], int | None] | None = None,
             init_kwargs: dict[str, Any] | None = None) -> int:
    """The body of every node's ``main()``: init, build, run, and always clean up.

    Sets the ROS environment defaults, ``rclpy.init(args=args, **init_kwargs)``, builds the node
    and calls ``run(node)`` for the exit code. Ctrl-C, SIGTERM and an external shutdown (also
    the RCLError of a context they invalidated mid-call) end quietly with ``interrupted``
    (unless ``finish`` decides); clean-up is not interrupted by another Ctrl-C. An exception of
    a ``refuse`` type raised by ``build`` (and by ``run`` too when ``refuse_while_running``) is
    logged on the ``name`` logger as "refusing to start: ..." and gives exit code 2. Finally
    ``finish(node)`` (its non-None result replaces the code, except after a refusal),
    ``node.destroy_node()`` and ``rclpy.try_shutdown()``. Before ``run`` the objects built so
    far are frozen out of the garbage collector (``gc.freeze``): a full collection in the run
    does not walk them.

    Returns:
        The process exit code.
    """
    set_ros_environment_defaults()
    if getattr(signal.getsignal(signal.SIGINT), 'startup_guard', False):
        signal.signal(signal.SIGINT, signal.default_int_handler)  # imports done: Ctrl-C as usual
    rclpy.init(args=list(args) if args is not None else None, **(init_kwargs or {}))
    node: NodeT | None = None
    code = interrupted
    refused = False
    refused_running = refuse if refuse_while_running else ()
    try:
        try:
            node = build()
        except refuse as exc:
            refused = True
            rclpy.logging.get_logger(name).error(f'refusing to start: {exc}')
        else:
            # Everything built so far lives as long as the process: out of the collector's
            # sight, so a full collection during the run does not walk it (milliseconds).
            gc.collect()
            gc.freeze()
            code = run(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while rclpy was inside a call (a wait set, a
        # publish, wait_for_all_acked): that is a stop, not a crash.
    except refused_running as exc:
        refused = True
        rclpy.logging.get_logger(name).error(f'refusing to start: {exc}')
    finally:
        # Clean-up runs to the end: a second Ctrl-C meanwhile would leave a traceback and a
        # half-destroyed node (SIGINT is ignored until it is done, then put back).
        main_thread = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
        try:
            if node is not None:
                try:
                    if finish is not None:
                        result = finish(node)
                        if result is not None:
                            code = result
                finally:
                    node.destroy_node()
            rclpy.try_shutdown()
        finally:
            if main_thread:
                signal.signal(signal.SIGINT, previous)
    return 2 if refused else code
