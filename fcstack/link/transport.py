"""Byte transports under the codec: UDP, TCP and serial, opened from pymavlink/MAVProxy strings.

Every transport has ``send(bytes)``, ``recv(timeout_s) -> bytes`` (``b""`` on timeout), ``fileno()``,
``close()`` and is a context manager. Sockets and ports are non-blocking and waited on with
``poll``, so a ready read costs one system call and a timeout never spins.

``open_link`` understands::

    udpin:HOST:PORT    bind; talk to whoever sends the first datagram, drop (and count) the rest
    udp:HOST:PORT      same as udpin
    udpout:HOST:PORT   send to HOST:PORT from an ephemeral port
    tcp:HOST:PORT      connect
    tcpin:HOST:PORT    listen, serve the first client
    DEVICE[,BAUD]      serial port, 8N1, default 921600 baud, low-latency mode where the driver has it

Opening problems raise ``LinkError`` with a one-line message; a peer that goes away (closed pty,
unplugged adapter, TCP hang-up) raises ``LinkClosed`` instead of returning empty reads forever.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import select
import socket
import sys
import time

import serial

from fcstack.link.errors import LinkClosed, LinkError

DEFAULT_BAUD = 921600
_RECV_SIZE = 65536
_UDP_RCVBUF = 1 << 20  # asked for; the kernel caps it at net.core.rmem_max
_SEND_TIMEOUT_S = 1.0
_TCP_CONNECT_TIMEOUT_S = 5.0
# Linux reports, with each datagram, how many the kernel dropped on a full receive queue (not in
# Python's socket module by name).
_SO_RXQ_OVFL = 40 if sys.platform.startswith("linux") else None
_ANCILLARY_SIZE = socket.CMSG_SPACE(4) if hasattr(socket, "CMSG_SPACE") else 0
# Transient UDP send failures: the datagram is lost, as UDP may lose it anyway.
_UDP_SEND_TRANSIENT = (errno.EAGAIN, errno.ENOBUFS, errno.ECONNREFUSED)


def _poll_ms(timeout_s: float | None, deadline: float | None) -> int | None:
    if timeout_s is None:
        return None
    remaining = deadline - time.monotonic()
    return max(0, math.ceil(remaining * 1000.0))


def _wait(poller: select.poll, timeout_s: float | None, deadline: float | None, fd: int | None = None) -> bool:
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


# ---------------------------------------------------------------------------------------- UDP


class UdpTransport(Transport):
    """One UDP socket. ``lock_to_first_sender``: udpin semantics (the first sender becomes the peer)."""

    def __init__(self, name: str, sock: socket.socket, peer: tuple | None, lock_to_first_sender: bool) -> None:
        super().__init__(name)
        self._sock = sock
        self._peer = peer
        self._lock = lock_to_first_sender
        self._poller = select.poll()
        self._poller.register(sock.fileno(), select.POLLIN)
        self._wait_fd = sock.fileno()
        self.dropped_foreign = 0  # datagrams from an address other than the peer (udpin)
        self.dropped_no_peer = 0  # sends before any peer was known (udpin)
        self.dropped_send = 0  # datagrams the kernel refused to queue
        self.dropped_kernel = 0  # datagrams lost on our full receive queue (Linux only, else 0)
        self._rxq_ovfl = False
        if _SO_RXQ_OVFL is not None and _ANCILLARY_SIZE:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._rxq_ovfl = True

    @property
    def peer(self) -> tuple | None:
        """Address datagrams are sent to (udpin: ``None`` until the first datagram)."""
        return self._peer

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
                    data, ancillary, _, addr = sock.recvmsg(_RECV_SIZE, _ANCILLARY_SIZE)
                    if ancillary:
                        # The kernel's running total, stamped on this datagram.
                        self.dropped_kernel = int.from_bytes(ancillary[0][2][:4], sys.byteorder)
                else:
                    data, addr = sock.recvfrom(_RECV_SIZE)
            except BlockingIOError:
                if not _wait(self._poller, timeout_s, deadline, self._wait_fd):
                    return b""
                continue
            except ConnectionRefusedError:
                continue
            except OSError as exc:
                if self._closed:
                    raise LinkClosed(f"{self.name}: link closed") from None
                raise LinkError(f"{self.name}: receive failed: {exc.strerror or exc}") from None
            if self._lock:
                if self._peer is None:
                    self._peer = addr
                elif addr != self._peer:
                    self.dropped_foreign += 1
                    if timeout_s is not None and time.monotonic() >= deadline:
                        return b""
                    continue
            return data

    def fileno(self) -> int:
        self._check_open()
        return self._sock.fileno()

    def close(self) -> None:
        if not self._closed:
            super().close()
            self._sock.close()


def _resolve(name: str, host: str, port: int, kind: int, passive: bool) -> tuple:
    try:
        infos = socket.getaddrinfo(host or None, port, type=kind, flags=socket.AI_PASSIVE if passive else 0)
    except socket.gaierror as exc:
        raise LinkError(f"{name}: cannot resolve host {host!r}: {exc.strerror}") from None
    # Prefer IPv4 like pymavlink does; fall back to whatever the resolver offers.
    infos.sort(key=lambda info: info[0] != socket.AF_INET)
    family, _, _, _, addr = infos[0]
    return family, addr


def _os_error(name: str, exc: OSError) -> LinkError:
    if exc.errno == errno.EADDRINUSE:
        return LinkError(f"{name}: address already in use")
    if exc.errno == errno.EADDRNOTAVAIL:
        return LinkError(f"{name}: address not available on this machine")
    if exc.errno == errno.ECONNREFUSED:
        return LinkError(f"{name}: connection refused")
    if isinstance(exc, (TimeoutError, socket.timeout)):
        return LinkError(f"{name}: timed out")
    return LinkError(f"{name}: {exc.strerror or exc}")


def open_udp_in(name: str, host: str, port: int) -> UdpTransport:
    family, addr = _resolve(name, host, port, socket.SOCK_DGRAM, passive=True)
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        # No SO_REUSEADDR: on Linux it would let a second UDP socket share the port silently.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF)
        sock.bind(addr)
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        raise _os_error(name, exc) from None
    return UdpTransport(name, sock, None, lock_to_first_sender=True)


def open_udp_out(name: str, host: str, port: int) -> UdpTransport:
    family, addr = _resolve(name, host, port, socket.SOCK_DGRAM, passive=False)
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_RCVBUF)
        sock.setblocking(False)
    except OSError as exc:
        sock.close()
        raise _os_error(name, exc) from None
    return UdpTransport(name, sock, addr, lock_to_first_sender=False)


# ---------------------------------------------------------------------------------------- TCP


def _write_all(name: str, write, fd: int, data: bytes) -> None:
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
                deadline = time.monotonic() + _SEND_TIMEOUT_S
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise LinkError(f"{name}: write timed out after {_SEND_TIMEOUT_S:g} s")
            poller = select.poll()
            poller.register(fd, select.POLLOUT)
            poller.poll(math.ceil(remaining * 1000.0))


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
        _write_all(self.name, self._sock.send, self._sock.fileno(), data)

    def _recv(self, timeout_s, deadline) -> bytes:
        while True:
            if self._sock is None and not self._accept():
                if not _wait(self._poller, timeout_s, deadline, self._wait_fd):
                    return b""
                continue
            try:
                data = self._sock.recv(_RECV_SIZE)
            except BlockingIOError:
                if not _wait(self._poller, timeout_s, deadline, self._wait_fd):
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
    _resolve(name, host, port, socket.SOCK_STREAM, passive=False)
    try:
        sock = socket.create_connection((host, port), timeout=_TCP_CONNECT_TIMEOUT_S)
    except OSError as exc:
        raise _os_error(name, exc) from None
    return TcpTransport(name, sock)


def open_tcp_server(name: str, host: str, port: int) -> TcpTransport:
    family, addr = _resolve(name, host, port, socket.SOCK_STREAM, passive=True)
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
        raise _os_error(name, exc) from None
    return TcpTransport(name, None, listener=sock)


# ------------------------------------------------------------------------------------- serial


class SerialTransport(Transport):
    """A serial port (or pty) configured by pyserial, read and written through its file descriptor."""

    def __init__(self, name: str, port: serial.Serial) -> None:
        super().__init__(name)
        self._port = port
        self._fd = port.fileno()
        self._poller = select.poll()
        self._poller.register(self._fd, select.POLLIN)
        self._wait_fd = self._fd

    def send(self, data: bytes) -> None:
        self._check_open()
        fd = self._fd
        _write_all(self.name, lambda view: os.write(fd, view), fd, data)

    def _recv(self, timeout_s, deadline) -> bytes:
        # Poll first: a tty in raw mode (VMIN=0) returns b"" both for "no data yet" and for a hang-up,
        # so only "ready, yet empty" means the device is gone.
        fd = self._fd
        while True:
            if not _wait(self._poller, timeout_s, deadline, self._wait_fd):
                return b""
            try:
                data = os.read(fd, _RECV_SIZE)
            except BlockingIOError:
                continue
            except OSError as exc:
                # EIO: the pty master closed or the USB adapter vanished.
                raise LinkClosed(f"{self.name}: device gone ({exc.strerror})") from None
            if not data:
                raise LinkClosed(f"{self.name}: device gone (hung up)")
            return data

    def fileno(self) -> int:
        self._check_open()
        return self._fd

    def close(self) -> None:
        if not self._closed:
            super().close()
            with contextlib.suppress(OSError, serial.SerialException):
                self._port.close()


def _serial_error(name: str, exc: Exception) -> LinkError:
    code = getattr(exc, "errno", None)
    if code == errno.ENOENT:
        return LinkError(f"{name}: no such device")
    if code == errno.EACCES:
        return LinkError(f"{name}: permission denied (is the user in the dialout group?)")
    if code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK):
        return LinkError(f"{name}: port in use by another process")
    if code is not None and code > 0:
        return LinkError(f"{name}: {os.strerror(code)}")
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return LinkError(f"{name}: {text}")


def open_serial(name: str, device: str, baud: int = DEFAULT_BAUD) -> SerialTransport:
    try:
        port = serial.Serial(
            port=device,
            baudrate=baud,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=0,
            exclusive=True,
        )
    except (serial.SerialException, OSError, ValueError) as exc:
        raise _serial_error(name, exc) from None
    # USB adapters otherwise hold bytes for their latency timer (16 ms by default on Linux); ptys and
    # drivers without the flag refuse, which is fine.
    with contextlib.suppress(ValueError, NotImplementedError, OSError, AttributeError):
        port.set_low_latency_mode(True)
    return SerialTransport(name, port)


# ------------------------------------------------------------------------------------- parsing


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


_SOCKET_KINDS = {
    "udpin": (open_udp_in, True),
    "udp": (open_udp_in, True),
    "udpout": (open_udp_out, False),
    "tcp": (open_tcp_client, False),
    "tcpin": (open_tcp_server, True),
}


def open_link(connection_string: str) -> Transport:
    """Open a transport from a pymavlink/MAVProxy connection string (see the module docstring)."""
    name = connection_string.strip()
    if not name:
        raise LinkError("empty connection string")
    kind, sep, rest = name.partition(":")
    if sep and kind.lower() in _SOCKET_KINDS:
        opener, bind = _SOCKET_KINDS[kind.lower()]
        host, port = _split_host_port(name, rest, bind)
        return opener(name, host, port)
    device, comma, baud_text = name.partition(",")
    if sep and not device.startswith("/"):
        raise LinkError(f"{name}: unknown link type {kind!r} (udpin, udpout, tcp, tcpin or a serial device)")
    baud = DEFAULT_BAUD
    if comma:
        try:
            baud = int(baud_text)
        except ValueError:
            raise LinkError(f"{name}: baud rate {baud_text!r} is not a number") from None
        if baud <= 0:
            raise LinkError(f"{name}: baud rate must be positive")
    return open_serial(name, device, baud)
