"""Give the control loop's waiting time to background work (the flight log), one small piece at a time.

``IdleWork(transport, work)`` is the transport the loop sees. Whenever the loop asks for input and
none is there yet, it runs ``work()`` (one message of the log writer: a few microseconds) and looks
again, until the work is done or input arrives; then it waits as the loop asked. A step is never
interrupted: the work happens between steps, in time the loop would have spent spinning or
sleeping, and an arriving sample waits at most for one piece of work.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from fcstack.transport import Transport


class IdleWork:
    def __init__(self, transport: Transport, *work: Callable[[], bool], clock=time.monotonic):
        self._t = transport
        self._work = work
        self._clock = clock
        self.datagrams = transport.datagrams

    def send(self, data: bytes) -> None:
        self._t.send(data)

    def recv(self, timeout_s: float | None) -> bytes:
        recv = self._t.recv
        data = recv(0.0)
        if data:
            return data
        deadline = None if timeout_s is None else self._clock() + timeout_s
        while self._one_piece():
            data = recv(0.0)
            if data:
                return data
            if deadline is not None and self._clock() >= deadline:
                return b""
        if deadline is None:
            return recv(None)
        return recv(max(0.0, deadline - self._clock())) if timeout_s > 0.0 else b""

    def _one_piece(self) -> bool:
        did = False
        for work in self._work:
            did = work() or did
        return did

    def bind_sender(self) -> None:
        self._t.bind_sender()

    def release_peer(self) -> None:
        self._t.release_peer()

    def close(self) -> None:
        self._t.close()
