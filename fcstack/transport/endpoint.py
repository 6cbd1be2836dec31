"""Connection strings, as pymavlink and MAVProxy write them, parsed once into an ``Endpoint``::

    udpin:HOST:PORT    bind; talk to whoever sends the first datagram, drop (and count) the rest
    udp:HOST:PORT      same as udpin
    udpout:HOST:PORT   send to HOST:PORT from an ephemeral port
    tcp:HOST:PORT      connect
    tcpin:HOST:PORT    listen, serve the first client
    DEVICE[,BAUD]      serial port, 8N1, default 921600 baud
"""

from __future__ import annotations

from dataclasses import dataclass

from fcstack.core.wire import SERIAL_BAUD
from fcstack.transport.errors import LinkError

SOCKET_KINDS = ("udpin", "udp", "udpout", "tcp", "tcpin")
_BINDS = {"udpin": True, "udp": True, "udpout": False, "tcp": False, "tcpin": True}


@dataclass(frozen=True, slots=True)
class Endpoint:
    """``kind`` is one of SOCKET_KINDS (with ``host``, ``port``) or ``serial`` (with ``device``, ``baud``)."""

    text: str
    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    @property
    def is_serial(self) -> bool:
        return self.kind == "serial"


def _split_host_port(name: str, rest: str, bind: bool) -> tuple[str, int]:
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise LinkError(f"{name}: expected HOST:PORT")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        port = int(port_text)
    except ValueError:
        raise LinkError(f"{name}: port {port_text!r} is not a number") from None
    low = 0 if bind else 1
    if not low <= port <= 65535:
        raise LinkError(f"{name}: port {port} out of range {low}..65535")
    if not host:
        if not bind:
            raise LinkError(f"{name}: missing host")
        host = "0.0.0.0"
    return host, port


def parse_endpoint(connection_string: str) -> Endpoint:
    """The endpoint a connection string names; ``LinkError`` with a one-line message when it names none."""
    name = connection_string.strip()
    if not name:
        raise LinkError("empty connection string")
    kind, sep, rest = name.partition(":")
    if sep and kind.lower() in _BINDS:
        kind = kind.lower()
        host, port = _split_host_port(name, rest, _BINDS[kind])
        return Endpoint(name, kind, host=host, port=port)
    device, comma, baud_text = name.partition(",")
    if sep and not device.startswith("/"):
        raise LinkError(f"{name}: unknown link type {kind!r} (udpin, udpout, tcp, tcpin or a serial device)")
    baud = SERIAL_BAUD
    if comma:
        try:
            baud = int(baud_text)
        except ValueError:
            raise LinkError(f"{name}: baud rate {baud_text!r} is not a number") from None
        if baud <= 0:
            raise LinkError(f"{name}: baud rate must be positive")
    return Endpoint(name, "serial", device=device, baud=baud)
