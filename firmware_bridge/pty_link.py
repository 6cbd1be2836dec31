"""The board's end of a new pseudo-terminal pair: a serial port that the companion opens by its path.

The slave side is put in raw mode (no echo, no line editing, no CR/LF translation) so MAVLink bytes
pass unaltered, and this end keeps a descriptor on it for its whole life: the master then never sees
a hang-up while no companion has the port open, and a companion may close and reopen it freely.

Like a UART, the master never blocks the board: bytes written while the companion does not read (the
kernel's pty buffer is full) are lost and counted.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import select
import time
import tty

from fcstack.transport import Transport
from fcstack.transport.errors import LinkClosed, LinkError

_RECV_SIZE = 65536


class PtyLink(Transport):
    """A transport on the master of a fresh pty; ``device`` is the slave's path (``/dev/pts/N``)."""

    def __init__(self) -> None:
        try:
            master, slave = os.openpty()
        except OSError as exc:
            raise LinkError(f"cannot open a pseudo-terminal: {exc.strerror or exc}") from None
        try:
            tty.setraw(slave)
            os.set_blocking(master, False)
            device = os.ttyname(slave)
        except OSError as exc:
            os.close(master)
            os.close(slave)
            raise LinkError(f"cannot set up the pseudo-terminal: {exc.strerror or exc}") from None
        super().__init__(device)
        self.device = device
        self._master, self._slave = master, slave
        self._poller = select.poll()
        self._poller.register(master, select.POLLIN)
        self.bytes_unread = 0  # lost because the companion was not reading (pty buffer full)
        self.writes_cut = 0  # writes that lost their tail: each cuts at most one frame, as a UART overrun

    def send(self, data: bytes) -> None:
        self._check_open()
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno == errno.EIO:
                raise LinkClosed(f"{self.name}: pseudo-terminal gone") from None
            raise LinkError(f"{self.name}: write failed: {exc.strerror or exc}") from None
        if n < len(data):
            self.bytes_unread += len(data) - n
            self.writes_cut += 1

    def _recv(self, timeout_s: float | None, deadline: float | None) -> bytes:
        while True:
            wait_ms = None if deadline is None else max(0, math.ceil((deadline - time.monotonic()) * 1000.0))
            if not self._poller.poll(wait_ms):
                return b""
            try:
                data = os.read(self._master, _RECV_SIZE)
            except BlockingIOError:
                if deadline is not None and time.monotonic() >= deadline:
                    return b""
                continue
            except OSError as exc:
                raise LinkClosed(f"{self.name}: pseudo-terminal gone ({exc.strerror})") from None
            if not data:  # cannot happen while this end holds the slave; never spin on it
                raise LinkClosed(f"{self.name}: pseudo-terminal hung up")
            return data

    def fileno(self) -> int:
        self._check_open()
        return self._master

    def close(self) -> None:
        if not self._closed:
            super().close()
            for fd in (self._master, self._slave):
                with contextlib.suppress(OSError):
                    os.close(fd)
