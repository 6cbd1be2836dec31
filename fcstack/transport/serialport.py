"""A serial port (or pty) at 8N1 through pyserial, in low-latency mode where the driver has it."""

from __future__ import annotations

import contextlib
import errno
import os
import select

import serial

from fcstack.core.wire import SERIAL_BAUD
from fcstack.transport.base import RECV_SIZE, Transport, wait_readable, write_all
from fcstack.transport.errors import LinkClosed, LinkError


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
        write_all(self.name, lambda view: os.write(fd, view), fd, data)

    def _recv(self, timeout_s, deadline) -> bytes:
        # Poll first: a tty in raw mode (VMIN=0) returns b"" both for "no data yet" and for a hang-up,
        # so only "ready, yet empty" means the device is gone.
        fd = self._fd
        while True:
            if not wait_readable(self._poller, timeout_s, deadline, self._wait_fd):
                return b""
            try:
                data = os.read(fd, RECV_SIZE)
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


def open_serial(name: str, device: str, baud: int = SERIAL_BAUD) -> SerialTransport:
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
