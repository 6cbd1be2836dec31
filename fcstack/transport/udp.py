"""UDP: ``udpin`` (serve one peer, bound by the caller after its handshake) and ``udpout`` (talk to one address)."""

from __future__ import annotations

import contextlib
import errno
import select
import socket
import sys
import time

from fcstack.transport.base import RECV_SIZE, Transport, os_error, resolve, wait_readable
from fcstack.transport.errors import LinkClosed, LinkError

_UDP_RCVBUF = 1 << 20  # asked for; the kernel caps it at net.core.rmem_max
# Linux reports, with each datagram, how many the kernel dropped on a full receive queue (not in
# Python's socket module by name).
_SO_RXQ_OVFL = 40 if sys.platform.startswith("linux") else None
_ANCILLARY_SIZE = socket.CMSG_SPACE(4) if hasattr(socket, "CMSG_SPACE") else 0
# Transient UDP send failures: the datagram is lost, as UDP may lose it anyway.
_UDP_SEND_TRANSIENT = (errno.EAGAIN, errno.ENOBUFS, errno.ECONNREFUSED)


class UdpTransport(Transport):
    """One UDP socket, one peer.

    udpout (``serves=False``): the peer is the address sent to; datagrams from any other address are
    dropped and counted. udpin (``serves=True``): until ``bind_sender`` every datagram is delivered (and
    its sender remembered), nothing is sent; the caller binds the sender of a datagram that completed its
    handshake (a genuine heartbeat, not merely the first datagram), and ``release_peer`` opens it again.
    """

    datagrams = True

    def __init__(self, name: str, sock: socket.socket, peer: tuple | None, serves: bool) -> None:
        super().__init__(name)
        self._sock = sock
        self._peer = peer
        self._serves = serves
        self.last_sender: tuple | None = None
        self._poller = select.poll()
        self._poller.register(sock.fileno(), select.POLLIN)
        self._wait_fd = sock.fileno()
        self.dropped_foreign = 0  # datagrams from an address other than the peer
        self.dropped_no_peer = 0  # sends before any peer was bound (udpin)
        self.dropped_send = 0  # datagrams the kernel refused to queue
        self.dropped_kernel = 0  # datagrams lost on our full receive queue (Linux only, else 0)
        self._rxq_ovfl = False
        if _SO_RXQ_OVFL is not None and _ANCILLARY_SIZE:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._rxq_ovfl = True

    @property
    def peer(self) -> tuple | None:
        """Address datagrams are sent to (udpin: ``None`` until a sender is bound)."""
        return self._peer

    def bind_sender(self) -> None:
        if self._serves and self._peer is None and self.last_sender is not None:
            self._peer = self.last_sender

    def release_peer(self) -> None:
        if self._serves:
            self._peer = None

    @property
    def local_address(self) -> tuple:
        return self._sock.getsockname()

    def send(self, data: bytes) -> None:
        self._check_open()
        if self._peer is None:
            self.dropped_no_peer += 1
            return
        try:
            self._sock.sendto(data, self._peer)
        except OSError as exc:
            if exc.errno in _UDP_SEND_TRANSIENT:
                self.dropped_send += 1
                return
            raise LinkError(f"{self.name}: send failed: {exc.strerror or exc}") from None

    def _recv(self, timeout_s, deadline) -> bytes:
        sock = self._sock
        while True:
            try:
                if self._rxq_ovfl:
                    data, ancillary, _, addr = sock.recvmsg(RECV_SIZE, _ANCILLARY_SIZE)
                    if ancillary:
                        # The kernel's running total, stamped on this datagram.
                        self.dropped_kernel = int.from_bytes(ancillary[0][2][:4], sys.byteorder)
                else:
                    data, addr = sock.recvfrom(RECV_SIZE)
            except BlockingIOError:
                if timeout_s == 0.0:  # a poll (the lockstep spin): the socket was just found empty
                    return b""
                if not wait_readable(self._poller, timeout_s, deadline, self._wait_fd):
                    return b""
                continue
            except ConnectionRefusedError:
                continue
            except OSError as exc:
                if self._closed:
                    raise LinkClosed(f"{self.name}: link closed") from None
                raise LinkError(f"{self.name}: receive failed: {exc.strerror or exc}") from None
            if self._heard(addr):
                return data
            if timeout_s is not None and time.monotonic() >= deadline:
                return b""

    def _heard(self, addr: tuple) -> bool:
        """A datagram came from ``addr``: whether to deliver it (a foreign one is dropped and counted)."""
        if self._peer is None:
            self.last_sender = addr
        elif addr != self._peer:
            self.dropped_foreign += 1
            return False
        return True

    def fileno(self) -> int:
        self._check_open()
        return self._sock.fileno()

    def close(self) -> None:
        if not self._closed:
            super().close()
            self._sock.close()


def open_udp_in(name: str, host: str, port: int) -> UdpTransport:
    family, addr = resolve(name, host, port, socket.SOCK_DGRAM, passive=True)
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        # No SO_REUSEADDR: on Linux it would let a second UDP socket share the port silently.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF)
        sock.bind(addr)
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        raise os_error(name, exc) from None
    return UdpTransport(name, sock, None, serves=True)


def open_udp_out(name: str, host: str, port: int) -> UdpTransport:
    family, addr = resolve(name, host, port, socket.SOCK_DGRAM, passive=False)
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF)
        # The ephemeral port is taken now (the kernel would at the first send), so it is known at once.
        sock.bind(("::" if family == socket.AF_INET6 else "0.0.0.0", 0))
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        raise os_error(name, exc) from None
    return UdpTransport(name, sock, addr, serves=False)


CLIENT_TIMEOUT_S = 5.0  # a udpin client not heard from for this long is no longer sent to (as mavlink-router)


class UdpClientsTransport(UdpTransport):
    """udpin for ground stations: serves every address heard in the last ``client_timeout_s`` seconds.

    Each datagram goes to every current client (a relay's broadcast, as mavlink-router and MAVProxy's
    outputs do); ``last_sender`` is who sent the datagram just received. Until a client speaks, sends are
    dropped and counted in ``dropped_no_peer``.
    """

    def __init__(self, name: str, sock: socket.socket, client_timeout_s: float = CLIENT_TIMEOUT_S,
                 clock=time.monotonic) -> None:
        super().__init__(name, sock, None, serves=True)
        self.client_timeout_s = client_timeout_s
        self._clock = clock
        self._heard_s: dict[tuple, float] = {}  # address -> when last heard (monotonic s)
        self.clients_seen = 0  # clients heard that were not current: new ones, and old ones back after a silence

    @property
    def clients(self) -> list[tuple]:
        """The addresses sent to now (heard within the timeout)."""
        limit = self._clock() - self.client_timeout_s
        for addr in [a for a, t in self._heard_s.items() if t < limit]:
            del self._heard_s[addr]
        return list(self._heard_s)

    def bind_sender(self) -> None:
        """Every client is served: nothing to bind."""

    def release_peer(self) -> None:
        """Every client is served: nothing to release."""

    def send(self, data: bytes) -> None:
        self._check_open()
        clients = self.clients
        if not clients:
            self.dropped_no_peer += 1
            return
        for addr in clients:
            try:
                self._sock.sendto(data, addr)
            except OSError as exc:
                if exc.errno in _UDP_SEND_TRANSIENT:
                    self.dropped_send += 1
                    continue
                raise LinkError(f"{self.name}: send failed: {exc.strerror or exc}") from None

    def _heard(self, addr: tuple) -> bool:
        if addr not in self._heard_s:
            self.clients_seen += 1
        self._heard_s[addr] = self._clock()
        self.last_sender = addr
        return True


def open_udp_clients(name: str, host: str, port: int) -> UdpClientsTransport:
    """udpin serving every client heard lately (ground stations), not only the first."""
    plain = open_udp_in(name, host, port)
    return UdpClientsTransport(name, plain._sock)
