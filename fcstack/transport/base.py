"""What every transport is: ``send(bytes)``, ``recv(timeout_s) -> bytes`` (``b""`` on timeout), ``fileno()``,
``close()``, a context manager; and the waiting and error mapping they share.

Sockets and ports are non-blocking and waited on with ``poll``/``select``, so a ready read costs one system
call and a timeout never spins.
"""

from __future__ import annotations

import errno
import math
import select
import socket
import time

from fcstack.transport.errors import LinkClosed, LinkError

RECV_SIZE = 65536
SEND_TIMEOUT_S = 1.0


def _poll_ms(timeout_s: float | None, deadline: float | None) -> int | None:
    if timeout_s is None:
        return None
    remaining = deadline - time.monotonic()
    return max(0, math.ceil(remaining * 1000.0))


def wait_readable(poller: select.poll, timeout_s: float | None, deadline: float | None, fd: int | None = None) -> bool:
    """True when ``fd`` (or the poller's descriptor) is ready before the deadline.

    With a deadline, ``select`` waits to the microsecond: ``poll`` counts whole milliseconds, which
    would make a real-time loop wake up to 1 ms late every period.
    """
    if timeout_s is None or fd is None:
        return bool(poller.poll(_poll_ms(timeout_s, deadline)))
    r, _, x = select.select((fd,), (), (fd,), max(0.0, deadline - time.monotonic()))
    return bool(r or x)


class Transport:
    """Base of all transports; subclasses fill in ``_recv`` and ``send``."""

    name: str
    datagrams = False  # True: every recv() returns one whole datagram (a frame never spans two)

    def __init__(self, name: str) -> None:
        self.name = name
        self._closed = False

    def send(self, data: bytes) -> None:
        raise NotImplementedError

    def recv(self, timeout_s: float | None) -> bytes:
        """Bytes that arrived within ``timeout_s`` seconds (``None``: wait forever); ``b""`` on timeout."""
        if self._closed:
            raise LinkClosed(f"{self.name}: link closed")
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        return self._recv(timeout_s, deadline)

    def _recv(self, timeout_s: float | None, deadline: float | None) -> bytes:
        raise NotImplementedError

    def fileno(self) -> int:
        raise NotImplementedError

    def bind_sender(self) -> None:
        """Talk only to whoever sent the last datagram from now on (a link that serves many: udpin)."""

    def release_peer(self) -> None:
        """Accept a new peer again."""

    def close(self) -> None:
        self._closed = True

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise LinkClosed(f"{self.name}: link closed")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name}{' closed' if self._closed else ''}>"


def resolve(name: str, host: str, port: int, kind: int, passive: bool) -> tuple:
    try:
        infos = socket.getaddrinfo(host or None, port, type=kind, flags=socket.AI_PASSIVE if passive else 0)
    except socket.gaierror as exc:
        raise LinkError(f"{name}: cannot resolve host {host!r}: {exc.strerror}") from None
    # Prefer IPv4 like pymavlink does; fall back to whatever the resolver offers.
    infos.sort(key=lambda info: info[0] != socket.AF_INET)
    family, _, _, _, addr = infos[0]
    return family, addr


def os_error(name: str, exc: OSError) -> LinkError:
    if exc.errno == errno.EADDRINUSE:
        return LinkError(f"{name}: address already in use")
    if exc.errno == errno.EADDRNOTAVAIL:
        return LinkError(f"{name}: address not available on this machine")
    if exc.errno == errno.ECONNREFUSED:
        return LinkError(f"{name}: connection refused")
    if isinstance(exc, (TimeoutError, socket.timeout)):
        return LinkError(f"{name}: timed out")
    return LinkError(f"{name}: {exc.strerror or exc}")


def write_all(name: str, write, fd: int, data: bytes) -> None:
    """Write everything or fail: a short write waits (bounded) for room, never spins."""
    view = memoryview(data)
    deadline = None
    while view:
        try:
            n = write(view)
        except BlockingIOError:
            n = 0
        except (BrokenPipeError, ConnectionResetError):
            raise LinkClosed(f"{name}: peer closed the link") from None
        except OSError as exc:
            if exc.errno == errno.EIO:
                raise LinkClosed(f"{name}: device gone ({exc.strerror})") from None
            raise LinkError(f"{name}: write failed: {exc.strerror or exc}") from None
        view = view[n:]
        if view:
            if deadline is None:
                deadline = time.monotonic() + SEND_TIMEOUT_S
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise LinkError(f"{name}: write timed out after {SEND_TIMEOUT_S:g} s")
            poller = select.poll()
            poller.register(fd, select.POLLOUT)
            poller.poll(math.ceil(remaining * 1000.0))
