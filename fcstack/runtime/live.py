"""Watching a run: the flight's channels streamed live to Foxglove over its WebSocket protocol.

``LiveView`` serves the same channels as the log (``/nav``, ``/foxglove/tf``, ...) with
``foxglove-sdk``'s server. With a log it adds the server to the log writer's channels, so each record
is encoded once, on the writer's side of the queue; without a log it runs a writer without file for
the same purpose. Either way the control loop only appends to a bounded queue (drops counted in the
writer's stats), and the server's own per-client backlog drops the oldest data for a slow viewer.
"""

from __future__ import annotations

import foxglove

from fcstack.core.errors import InputError
from fcstack.logs import FlightLogWriter, LogStats

DEFAULT_FOXGLOVE = "127.0.0.1:8765"


class LiveViewError(InputError):
    """A bad ``--foxglove`` address, or a server that cannot start; one line."""


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` or ``PORT`` (on the loopback address) as ``(host, port)``; LiveViewError if neither."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        host, port = "127.0.0.1", text
    try:
        number = int(port)
    except ValueError:
        raise LiveViewError(f"--foxglove {text}: expected HOST:PORT or PORT") from None
    if not 0 <= number <= 65535:
        raise LiveViewError(f"--foxglove {text}: port {number} is not 0..65535")
    return host, number


class LiveView:
    """A Foxglove WebSocket server fed the flight's records. ``sink``: the writer the records go to."""

    def __init__(self, address: str, writer: FlightLogWriter | None = None, time_base: str = "",
                 name: str = "fcstack"):
        host, port = parse_address(address)
        self.own_sink = writer is None
        self.sink = FlightLogWriter(None, time_base=time_base) if writer is None else writer
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.sink.context)
        except Exception as exc:  # noqa: BLE001 (the SDK raises RuntimeError for a port in use, bad host...)
            if self.own_sink:
                self.sink.close()
            raise LiveViewError(f"--foxglove {address}: cannot start the server: {exc}") from None
        self.address = f"ws://{host}:{self.server.port}"

    def close(self) -> LogStats | None:
        """Stops the server; returns the stats of its own writer (None when it shared the log's)."""
        self.server.stop()
        return self.sink.close() if self.own_sink else None
