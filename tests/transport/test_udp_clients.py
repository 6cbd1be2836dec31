"""udpin for ground stations: every client heard lately is served, a silent one is dropped after the timeout."""

from __future__ import annotations

import socket

from fcstack.transport import UdpClientsTransport, open_gcs_link


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def client() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def test_serves_every_recent_client_and_forgets_silent_ones():
    plain = open_gcs_link("udpin:127.0.0.1:0")
    assert isinstance(plain, UdpClientsTransport)
    clock = Clock()
    link = UdpClientsTransport("gcs", plain._sock, client_timeout_s=5.0, clock=clock)
    addr = link.local_address
    a, b = client(), client()
    try:
        link.send(b"nobody yet")
        assert link.dropped_no_peer == 1
        a.sendto(b"hello from a", addr)
        assert link.recv(2.0) == b"hello from a"
        clock.t += 3.0
        b.sendto(b"hello from b", addr)
        assert link.recv(2.0) == b"hello from b" and link.last_sender == b.getsockname()
        link.send(b"to both")
        assert a.recvfrom(100)[0] == b"to both" and b.recvfrom(100)[0] == b"to both"
        clock.t += 3.0  # a silent for 6 s, b for 3 s
        assert link.clients == [b.getsockname()]
        link.send(b"to b")
        assert b.recvfrom(100)[0] == b"to b"
        a.settimeout(0.2)
        try:
            got = a.recvfrom(100)[0]
        except TimeoutError:
            got = None
        assert got is None
        a.sendto(b"back", addr)  # a speaks again: served again
        assert link.recv(2.0) == b"back" and set(link.clients) == {a.getsockname(), b.getsockname()}
        assert link.clients_seen == 3  # a, b, and a again after it timed out
        link.bind_sender()  # never narrows to one client
        assert len(link.clients) == 2
    finally:
        a.close()
        b.close()
        link.close()
