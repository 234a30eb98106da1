"""A Foxglove WebSocket server that forwards the loop's wire CDR bytes, one channel per topic.

Built on the Foxglove SDK (``foxglove-sdk``, the official Rust server behind Python bindings):
each topic is a channel with message encoding ``cdr`` and its ``ros2msg`` schema (the same text
the bag's schema records hold), so Foxglove decodes it exactly like ``foxglove_bridge``'s. The
run's manifest (scenario, delay model, gains, ...) is served as read-only parameters
(``Capability.Parameters``), one per manifest key, the value as JSON text.

Never blocking: :meth:`LiveServer.log` hands the bytes to the SDK, which queues them per client
(``backlog`` messages) on its own threads; when a client's queue is full the oldest message is
dropped for that client only. The SDK does not report those drops to Python, so the server
counts them from the SDK's own throttled warnings (``dropped_messages``).
"""

from __future__ import annotations

import json
import logging
import re
import threading
from typing import Any, Mapping, cast

from delay_tools.bags.writer import ros2msg_definition
from delay_tools.errors import BagError, LiveViewError

#: Per-client queue of the live run: about one second of the loop's busiest topics at 1 kHz.
DEFAULT_BACKLOG = 4096


def foxglove_available() -> bool:
    """Whether the Foxglove SDK (``pip install foxglove-sdk``) can be imported."""
    try:
        import foxglove  # noqa: F401, PLC0415
    except ImportError:
        return False
    return True


class _DropCounter(logging.Handler):
    """Counts the messages the SDK reports as dropped for slow clients (from its log)."""

    _NUMBER = re.compile(r'(\d+)\s+(?:messages?\s+)?dropped|dropped\s+(\d+)', re.IGNORECASE)

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.dropped = 0
        self.events = 0
        self._lock = threading.Lock()

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if 'drop' not in text.lower():
            return
        match = self._NUMBER.search(text)
        with self._lock:
            self.events += 1
            self.dropped += int(next(g for g in match.groups() if g)) if match else 1


class LiveServer:
    """One Foxglove WebSocket server: channels for ``topics``, the manifest as parameters.

    Args:
        topics: topic -> ROS type (``pkg/msg/Type``) of every channel to advertise.
        host: interface to bind (``127.0.0.1`` unless the user asks otherwise).
        port: TCP port (0: any free port; see :attr:`port`).
        parameters: served read-only to clients; values that are not strings become JSON text.
        backlog: messages queued per client before the oldest is dropped for that client.
        name: the server name clients show.

    Raises:
        LiveViewError: the SDK is missing, a type is unknown, or the port cannot be bound.
    """

    def __init__(self, topics: Mapping[str, str], *, host: str = '127.0.0.1', port: int = 8765,
                 parameters: Mapping[str, Any] | None = None, backlog: int = DEFAULT_BACKLOG,
                 name: str = 'delay-loop') -> None:
        try:
            import foxglove  # noqa: PLC0415 - optional dependency, only with --foxglove
            from foxglove import Channel, Schema  # noqa: PLC0415
            from foxglove.websocket import Capability  # noqa: PLC0415
        except ImportError as exc:
            raise LiveViewError(f'the live view needs the Foxglove SDK (pip install '
                                f'foxglove-sdk): {exc}') from None
        self._params = {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True)
                        for k, v in (parameters or {}).items()}
        self.subscriptions: dict[str, int] = {}
        self._drops = _DropCounter()
        logging.getLogger('foxglove').addHandler(self._drops)
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        schemas: dict[str, Any] = {}
        for topic, msgtype in topics.items():
            if msgtype not in schemas:
                try:
                    text = ros2msg_definition(msgtype)
                except BagError as exc:
                    raise LiveViewError(f'topic {topic}: type {msgtype!r} has no ros2msg '
                                        f'definition: {exc}') from None
                schemas[msgtype] = Schema(name=msgtype, encoding='ros2msg', data=text.encode())
            self._channels[topic] = Channel(topic, schema=schemas[msgtype],
                                            message_encoding='cdr', context=self._context)
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, context=self._context,
                capabilities=[Capability.Parameters], server_listener=cast(Any, _Listener(self)),
                message_backlog_size=backlog)
        except Exception as exc:  # noqa: BLE001 - the SDK raises plain RuntimeError/OSError
            logging.getLogger('foxglove').removeHandler(self._drops)
            raise LiveViewError(f'cannot start the Foxglove server on {host}:{port}: {exc}') \
                from None
        self.host = host

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://host:port``, what Foxglove's "Open connection" takes."""
        return f'ws://{self.host}:{self.port}'

    @property
    def dropped_messages(self) -> int:
        """Messages the SDK dropped for slow clients (as far as its warnings report them)."""
        return self._drops.dropped

    @property
    def parameters(self) -> dict[str, str]:
        """The parameters served to clients (name -> JSON or plain text)."""
        return dict(self._params)

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one message's CDR bytes to every subscribed client (never blocks; unknown
        topics are ignored)."""
        channel = self._channels.get(topic)
        if channel is not None:
            channel.log(data, log_time=log_time_ns)

    def broadcast_time(self, time_ns: int) -> None:
        """Tell clients the current (playback) time, ns."""
        self._server.broadcast_time(time_ns)

    def stop(self) -> None:
        """Close every connection and the port."""
        try:
            self._server.stop()
        finally:
            logging.getLogger('foxglove').removeHandler(self._drops)

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class _Listener:
    """The SDK's server listener: serves the parameters, tracks subscriptions."""

    def __init__(self, server: LiveServer) -> None:
        self._server = server

    def on_subscribe(self, client: Any, channel: Any) -> None:
        subs = self._server.subscriptions
        subs[channel.topic] = subs.get(channel.topic, 0) + 1

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        subs = self._server.subscriptions
        subs[channel.topic] = max(0, subs.get(channel.topic, 0) - 1)

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Any]:
        from foxglove import Parameter  # noqa: PLC0415
        params = self._server.parameters
        names = param_names or sorted(params)
        return [Parameter(name, value=params[name]) for name in names if name in params]

    def on_set_parameters(self, client: Any, parameters: list[Any],
                          request_id: str | None = None) -> list[Any]:
        # Read-only: answer with the current values, whatever was asked.
        return self.on_get_parameters(client, [p.name for p in parameters], request_id)
