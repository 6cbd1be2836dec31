"""Byte transports under the codec (the I/O edge): UDP, TCP and serial, opened from connection strings.

Opening problems raise ``LinkError`` with a one-line message; a peer that goes away (closed pty,
unplugged adapter, TCP hang-up) raises ``LinkClosed`` instead of returning empty reads forever.
"""

from __future__ import annotations

from fcstack.transport.base import Transport
from fcstack.transport.endpoint import Endpoint, parse_endpoint
from fcstack.transport.errors import LinkClosed, LinkError
from fcstack.transport.serialport import SerialTransport, open_serial
from fcstack.transport.tcp import TcpTransport, open_tcp_client, open_tcp_server
from fcstack.transport.udp import (
    UdpClientsTransport,
    UdpTransport,
    open_udp_clients,
    open_udp_in,
    open_udp_out,
)

_OPENERS = {"udpin": open_udp_in, "udp": open_udp_in, "udpout": open_udp_out, "tcp": open_tcp_client,
            "tcpin": open_tcp_server}


def open_link(connection_string: str) -> Transport:
    """Open a transport from a pymavlink/MAVProxy connection string (see ``fcstack.transport.endpoint``)."""
    ep = parse_endpoint(connection_string)
    if ep.is_serial:
        return open_serial(ep.text, ep.device, ep.baud)
    return _OPENERS[ep.kind](ep.text, ep.host, ep.port)


def open_gcs_link(connection_string: str) -> Transport:
    """A ground-station link: as ``open_link``, but ``udpin``/``udp`` serve every client heard lately."""
    ep = parse_endpoint(connection_string)
    if ep.kind in ("udpin", "udp"):
        return open_udp_clients(ep.text, ep.host, ep.port)
    return open_link(connection_string)


__all__ = ["Endpoint", "LinkClosed", "LinkError", "SerialTransport", "TcpTransport", "Transport", "UdpClientsTransport",
           "UdpTransport", "open_gcs_link", "open_link", "parse_endpoint"]
