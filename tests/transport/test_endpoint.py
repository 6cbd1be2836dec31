"""Connection strings, parsed once for every user (the transports and the serial budget)."""

from __future__ import annotations

import pytest

from fcstack.transport import LinkError
from fcstack.transport.endpoint import parse_endpoint


@pytest.mark.parametrize(
    ("conn", "kind", "where"),
    [
        ("/dev/ttyUSB0", "serial", ("/dev/ttyUSB0", 921600)),
        ("/dev/ttyUSB0,115200", "serial", ("/dev/ttyUSB0", 115200)),
        ("/dev/pts/3,921600", "serial", ("/dev/pts/3", 921600)),
        ("udpout:127.0.0.1:14560", "udpout", ("127.0.0.1", 14560)),
        ("UDPIN:0.0.0.0:14560", "udpin", ("0.0.0.0", 14560)),
        ("udpin::14550", "udpin", ("0.0.0.0", 14550)),
        ("tcp:localhost:5760", "tcp", ("localhost", 5760)),
        ("tcpin:0.0.0.0:5760", "tcpin", ("0.0.0.0", 5760)),
        ("udpout:[::1]:14550", "udpout", ("::1", 14550)),
    ],
)
def test_each_kind_parses(conn, kind, where):
    ep = parse_endpoint(conn)
    assert ep.kind == kind
    assert ((ep.device, ep.baud) if ep.is_serial else (ep.host, ep.port)) == where


@pytest.mark.parametrize("conn", ["/dev/ttyUSB0,fast", "/dev/ttyUSB0,0", "", "bogus:1:2", "udpout::14550", "udpin:1"])
def test_bad_strings_are_one_line_link_errors(conn):
    with pytest.raises(LinkError) as e:
        parse_endpoint(conn)
    assert "\n" not in str(e.value)
