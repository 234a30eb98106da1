"""Live view: a Foxglove WebSocket server (``foxglove.websocket.v1``) for running and recorded loops."""

from delay_tools.live.server import LiveServer, foxglove_available

__all__ = ['LiveServer', 'foxglove_available']
