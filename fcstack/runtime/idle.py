"""Give the control loop's waiting time to background work (the flight log, the ground stations), one small
piece at a time.

``IdleWork(transport, work...)`` is the transport the loop sees. Whenever the loop asks for input and
none is there yet, it runs ``work()`` (one message of the log writer, one ground-station datagram or
telemetry message: a few to a few tens of microseconds) and looks again, until the work is done or input
arrives; then it waits as the loop asked. A step is never interrupted: the work happens between steps, in
time the loop would have spent spinning or sleeping, and an arriving sample waits at most for one piece
of work.

``wake``: more work may arrive while the loop waits (a ground station's datagram, a telemetry message
falling due). It returns the descriptors to watch and when the next piece falls due; the wait then
watches them beside the transport, does that work, and goes on waiting until input or the loop's deadline.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable

from fcstack.core.interrupts import hold, release
from fcstack.transport import Transport

Wake = Callable[[], tuple[list[int], float]]


class IdleWork:
    def __init__(self, transport: Transport, *work: Callable[[], bool], clock=time.monotonic,
                 wake: Wake | None = None):
        self._t = transport
        self._work = work
        self._clock = clock
        self._wake = wake
        self.datagrams = transport.datagrams

    def send(self, data: bytes) -> None:
        self._t.send(data)

    def recv(self, timeout_s: float | None) -> bytes:
        recv = self._t.recv
        data = recv(0.0)
        if data:
            return data
        deadline = None if timeout_s is None else self._clock() + timeout_s
        data, late = self._work_until_input(deadline)
        if data or late:
            return data
        if self._wake is not None and (timeout_s is None or timeout_s > 0.0):
            return self._wait_watching(deadline)
        if deadline is None:
            return recv(None)
        return recv(max(0.0, deadline - self._clock())) if timeout_s > 0.0 else b""

    def _wait_watching(self, deadline: float | None) -> bytes:
        """Wait for the transport until ``deadline``, doing the work that arrives or falls due meanwhile."""
        recv, fd = self._t.recv, self._t.fileno()
        while True:
            fds, due_s = self._wake()
            now = self._clock()
            until = due_s if deadline is None else min(deadline, due_s)
            timeout = None if until == float("inf") else max(0.0, until - now)
            ready, _, _ = select.select([fd, *fds], (), (), timeout)
            if fd in ready:
                data = recv(0.0)
                if data:
                    return data
            data, late = self._work_until_input(deadline)
            if data or late or (deadline is not None and self._clock() >= deadline):
                return data

    def _work_until_input(self, deadline: float | None) -> tuple[bytes, bool]:
        """Pieces of work until input arrives, the work runs out or the deadline passes: (the input or b"",
        whether the deadline passed)."""
        recv = self._t.recv
        while self._one_piece():
            data = recv(0.0)
            if data:
                return data, False
            if deadline is not None and self._clock() >= deadline:
                return b"", True
        return b"", False

    def _one_piece(self) -> bool:
        did = False
        hold()  # a stop signal waits for the piece to finish (``fcstack.core.interrupts``)
        try:
            for work in self._work:
                did = work() or did
        finally:
            release()
        return did

    def fileno(self) -> int:
        return self._t.fileno()

    def bind_sender(self) -> None:
        self._t.bind_sender()

    def release_peer(self) -> None:
        self._t.release_peer()

    def close(self) -> None:
        self._t.close()
