"""How every node process waits for work: the executor strategy, chosen in one place.

``events`` (default): rclpy's ``EventsExecutor`` driven by a ``spin_once(timeout_sec=...)`` loop.
It is the fastest shape measured on this machine across processes (README "Benchmark"); its own
``spin()`` stalls across processes and ignores signals, so the loop here drives it and checks the
context and the stop condition between calls. ``single``: rclpy's ``SingleThreadedExecutor`` in
the same loop (the previous behaviour; it also delivers the rmw message info, which the events
executor cannot). ``waitset``: no executor: :class:`WaitSetSpinner` waits on one rcl wait set
holding the node's subscriptions and timers and takes each ready message itself (measured
against the others by the bench's ping-pong floor).

Choose with the environment variable ``DELAY_LOOP_EXECUTOR`` (``events``, ``single`` or
``waitset``); the launcher passes the environment on to every node, and the bench reports the
strategy it ran.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .errors import PlantError

#: Environment variable that selects the strategy.
EXECUTOR_ENV = 'DELAY_LOOP_EXECUTOR'
#: The strategies, the default first.
STRATEGIES = ('events', 'single', 'waitset')
#: Longest wait of one ``spin_once`` (s): how often the loop looks at its stop condition and the
#: context (a signal, a shutdown); the events executor returns as soon as it ran one callback.
SPIN_TIMEOUT = 0.05


def executor_strategy(strategy: str | None = None) -> str:
    """The strategy to use: ``strategy`` if given, else ``$DELAY_LOOP_EXECUTOR``, else ``events``.

    Raises:
        PlantError: not one of :data:`STRATEGIES`.
    """
    chosen = strategy if strategy is not None else os.environ.get(EXECUTOR_ENV, '') or STRATEGIES[0]
    if chosen not in STRATEGIES:
        raise PlantError(f'{EXECUTOR_ENV}={chosen!r}: expected one of {list(STRATEGIES)}')
    return chosen


def delivers_message_info(strategy: str | None = None) -> bool:
    """Whether subscriptions spun by ``strategy`` can receive the rmw message info."""
    return executor_strategy(strategy) != 'events'


def make_executor(*, context: Context | None = None, strategy: str | None = None) -> Any:
    """A new executor of ``strategy`` (see :func:`executor_strategy`) on ``context``.

    Returns:
        An rclpy ``Executor``, or a :class:`WaitSetSpinner` (the same ``add_node`` /
        ``spin_once`` / ``shutdown`` calls).
    """
    chosen = executor_strategy(strategy)
    if chosen == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if chosen == 'waitset':
        return WaitSetSpinner(context=context)
    return SingleThreadedExecutor(context=context)


class WaitSetSpinner:
    """Executor-shaped loop over one rcl wait set: the nodes' subscriptions and timers.

    ``spin_once`` waits (at most ``timeout_sec``) for any of them, then takes every ready message
    and calls its callback (with the message info where the callback takes two arguments), and
    runs every ready timer. Entities are collected again on each call, so subscriptions created
    later (the recorder's gate) are included. No guard conditions, services or waitables: the
    project's nodes have none.
    """

    def __init__(self, *, context: Context | None = None, subscriptions: bool = True) -> None:
        from rclpy.utilities import get_default_context
        self.context = context if context is not None else get_default_context()
        self._nodes: list[Node] = []
        #: False: timers only (the caller takes the messages itself, e.g. the recorder's poll).
        self.subscriptions = subscriptions

    def add_node(self, node: Node) -> bool:
        """Spin ``node`` too; False if it was already added."""
        if node in self._nodes:
            return False
        self._nodes.append(node)
        return True

    def remove_node(self, node: Node) -> None:
        """Stop spinning ``node``."""
        if node in self._nodes:
            self._nodes.remove(node)

    def get_nodes(self) -> list[Node]:
        """The nodes spun."""
        return list(self._nodes)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        """Forget every node (the wait set is built per call)."""
        self._nodes.clear()
        return True

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait for one batch of ready subscriptions/timers and run their callbacks."""
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.subscription import Subscription
        subs = [s for n in self._nodes for s in n.subscriptions] if self.subscriptions else []
        timers = [t for n in self._nodes for t in n.timers if not t.is_canceled()]
        wait_set = _rclpy.WaitSet(len(subs), 0, len(timers), 0, 0, 0, self.context.handle)
        for sub in subs:
            wait_set.add_subscription(sub.handle)
        for timer in timers:
            wait_set.add_timer(timer.handle)
        wait_set.wait(-1 if timeout_sec is None else int(timeout_sec * 1e9))
        if not self.context.ok():
            return
        ready_subs = wait_set.get_ready_entities('subscription')
        ready_timers = wait_set.get_ready_entities('timer')
        for timer in timers:
            if timer.handle.pointer in ready_timers and timer.handle.is_timer_ready():
                timer.handle.call_timer()
                timer.callback()
        for sub in subs:
            if sub.handle.pointer not in ready_subs:
                continue
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                continue
            if sub._callback_type is Subscription.CallbackType.MessageOnly:
                sub.callback(taken[0])
            else:
                sub.callback(*taken)


def spin_until(executor: Any, done: Callable[[], bool], *,
               timeout_sec: float = SPIN_TIMEOUT) -> None:
    """Run ``executor``'s callbacks until ``done()`` or its context shuts down."""
    context = executor.context
    while context.ok() and not done():
        executor.spin_once(timeout_sec=timeout_sec)


#: spin_paced: how long the pacing thread sleeps after a step when it is still behind schedule,
#: s; it never runs without blocking (a SCHED_FIFO thread would hold a whole CPU).
BEHIND_SLEEP = 5e-5


#: The busy wait of :func:`spin_paced` is at most this fraction of the period.
BUSY_WAIT_FRACTION = 0.25


def capped_busy_wait(busy_wait: float, period_s: float) -> float:
    """``busy_wait`` (s) cut to :data:`BUSY_WAIT_FRACTION` of the period ``period_s`` (s), so
    the pacing thread sleeps through most of every period."""
    return min(busy_wait, BUSY_WAIT_FRACTION * period_s)


def spin_paced(executor: Any, done: Callable[[], bool], next_due: Callable[[], float | None],
               on_due: Callable[[], None], *, busy_wait: float = 0.0,
               clock: Callable[[], float] = time.monotonic,
               sleep: Callable[[float], None] = time.sleep) -> None:
    """Run ``executor``'s callbacks, and ``on_due()`` whenever the deadline ``next_due()`` came.

    The realtime plant's loop: it waits for its messages in ``spin_once`` until ``busy_wait``
    seconds before the deadline (monotonic ``clock`` seconds), then polls the clock, still taking
    whatever message arrives (``spin_once(0)``), and calls ``on_due()`` at the deadline. A
    sleeping CPU wakes up late (README "Benchmark", realtime); polling the last stretch keeps
    the step on time. After a step it takes one message; if the next deadline has already passed
    (behind schedule) it also sleeps :data:`BEHIND_SLEEP`, so the thread blocks at least once per
    step. ``next_due()`` None: no deadline yet (wait :data:`SPIN_TIMEOUT`). Stops when ``done()``
    or the context shuts down.
    """
    context = executor.context
    while context.ok() and not done():
        due = next_due()
        if due is None:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
            continue
        wait = due - clock()
        if wait > busy_wait:
            executor.spin_once(timeout_sec=min(wait - busy_wait, SPIN_TIMEOUT))
            continue
        while clock() < due and context.ok():
            executor.spin_once(timeout_sec=0.0)
        on_due()
        executor.spin_once(timeout_sec=0.0)  # one message per step, even behind schedule
        following = next_due()
        if following is not None and following <= clock():
            sleep(BEHIND_SLEEP)


def spin_node_until(node: Node, done: Callable[[], bool], *, strategy: str | None = None,
                    executor: Any = None,
                    loop: Callable[[Any], None] | None = None) -> None:
    """Spin ``node`` alone with the chosen strategy until ``done()`` or shutdown.

    ``loop(executor)``: the loop to run instead of :func:`spin_until` (e.g. :func:`spin_paced`).
    """
    own = executor is None
    if own:
        executor = make_executor(context=node.context, strategy=strategy)
    executor.add_node(node)
    try:
        if loop is not None:
            loop(executor)
        else:
            spin_until(executor, done)
    finally:
        executor.remove_node(node)
        if own:
            executor.shutdown()
