"""TCP: ``tcp`` (connect) and ``tcpin`` (listen, serve the first client)."""

from __future__ import annotations

import select
import socket

from fcstack.transport.base import RECV_SIZE, Transport, os_error, resolve, wait_readable, write_all
from fcstack.transport.errors import LinkClosed, LinkError

_TCP_CONNECT_TIMEOUT_S = 5.0


class TcpTransport(Transport):
    """A TCP byte stream; ``listener`` given: tcpin, the first client to connect is served."""

    def __init__(self, name: str, sock: socket.socket | None, listener: socket.socket | None = None) -> None:
        super().__init__(name)
        self._sock = sock
        self._listener = listener
        self._poller = select.poll()
        self._poller.register((sock or listener).fileno(), select.POLLIN)
        self._wait_fd = (sock or listener).fileno()
        self.dropped_no_peer = 0  # sends before a client connected (tcpin)
        if sock is not None:
            self._tune(sock)

    @staticmethod
    def _tune(sock: socket.socket) -> None:
        sock.setblocking(False)
        # Frames are small and latency-critical: no Nagle delay.
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    @property
    def connected(self) -> bool:
        return self._sock is not None

    @property
    def local_address(self) -> tuple:
        return (self._listener or self._sock).getsockname()

    def _accept(self) -> bool:
        try:
            sock, _ = self._listener.accept()
        except BlockingIOError:
            return False
        except OSError as exc:
            raise LinkError(f"{self.name}: accept failed: {exc.strerror or exc}") from None
        self._tune(sock)
        self._poller.unregister(self._listener.fileno())
        self._listener.close()
        self._listener = None
        self._sock = sock
        self._poller.register(sock.fileno(), select.POLLIN)
        self._wait_fd = sock.fileno()
        return True

    def send(self, data: bytes) -> None:
        self._check_open()
        if self._sock is None and not self._accept():
            self.dropped_no_peer += 1
            return
        write_all(self.name, self._sock.send, self._sock.fileno(), data)

    def _recv(self, timeout_s, deadline) -> bytes:
        while True:
            if self._sock is None and not self._accept():
                if not wait_readable(self._poller, timeout_s, deadline, self._wait_fd):
                    return b""
                continue
            try:
                data = self._sock.recv(RECV_SIZE)
            except BlockingIOError:
                if not wait_readable(self._poller, timeout_s, deadline, self._wait_fd):
                    return b""
                continue
            except (ConnectionResetError, BrokenPipeError):
                raise LinkClosed(f"{self.name}: peer closed the link") from None
            except OSError as exc:
                raise LinkError(f"{self.name}: receive failed: {exc.strerror or exc}") from None
            if not data:
                raise LinkClosed(f"{self.name}: peer closed the link")
            return data

    def fileno(self) -> int:
        """The connected socket, or the listening one while a tcpin link waits for its client."""
        self._check_open()
        return (self._sock or self._listener).fileno()

    def close(self) -> None:
        if not self._closed:
            super().close()
            for s in (self._sock, self._listener):
                if s is not None:
                    s.close()


def open_tcp_client(name: str, host: str, port: int) -> TcpTransport:
    resolve(name, host, port, socket.SOCK_STREAM, passive=False)
    try:
        sock = socket.create_connection((host, port), timeout=_TCP_CONNECT_TIMEOUT_S)
    except OSError as exc:
        raise os_error(name, exc) from None
    return TcpTransport(name, sock)


def open_tcp_server(name: str, host: str, port: int) -> TcpTransport:
    family, addr = resolve(name, host, port, socket.SOCK_STREAM, passive=True)
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        # Lets a restarted server rebind while old connections sit in TIME_WAIT; a live listener
        # on the port still makes bind fail.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(addr)
        sock.listen(1)
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        raise os_error(name, exc) from None
    return TcpTransport(name, None, listener=sock)
