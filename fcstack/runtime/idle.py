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

A piece is not started when it would likely still run as the input arrives (``InputDue``): the loop
learns how long after its answer the next input comes (in lockstep, the peer's turn) and what a piece
costs, and in the last piece's length before that instant it only watches for input. Outside that window
(the input late, or no answer sent) the work goes on as before, so it is delayed, never starved.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable

from fcstack.core.interrupts import hold, release
from fcstack.transport import Transport

Wake = Callable[[], tuple[list[int], float]]


class InputDue:
    """When the next input is likely, from the loop's own turns: the time from the first datagram sent
    after an input to the last input before the next send (in lockstep, the peer's whole turn; in real
    time, the sample period), and the mean cost of a piece of work.

    The turn estimate falls fast and rises slowly (a piece that ran past an arrival makes that turn look
    longer than it was). No piece starts in the window from one mean piece before the input is due to the
    instant it is due (``held_until``)."""

    __slots__ = ("turn_s", "piece_s", "sent_at", "input_at")

    FALL, RISE, PIECE = 0.125, 1.0 / 16.0, 0.125  # weights of a new observation

    def __init__(self) -> None:
        self.turn_s = 0.0  # 0: nothing learnt yet, nothing held
        self.piece_s = 0.0
        self.sent_at: float | None = None  # the first send of this turn
        self.input_at: float | None = None  # the last input since then

    def sent(self, now: float) -> None:
        if self.input_at is not None and self.sent_at is not None:
            turn = self.input_at - self.sent_at
            if turn >= 0.0:
                w = self.FALL if turn < self.turn_s else self.RISE
                self.turn_s = turn if self.turn_s == 0.0 else self.turn_s + w * (turn - self.turn_s)
        if self.input_at is not None or self.sent_at is None:
            self.sent_at, self.input_at = now, None

    def received(self, now: float) -> None:
        self.input_at = now

    def piece(self, cost_s: float) -> None:
        if self.piece_s == 0.0:
            self.piece_s = cost_s
        else:  # a rare long piece (a flush, a compressed chunk) is clipped: it would hold back every turn after it
            self.piece_s += self.PIECE * (min(cost_s, 2.0 * self.piece_s) - self.piece_s)

    def holds(self, now: float) -> bool:
        """True while a piece started now would likely still run when the input arrives."""
        return self.held_until(now) is not None

    def held_until(self, now: float) -> float | None:
        """The end of the window that holds at ``now`` (the input's likely arrival), or None."""
        if self.sent_at is None or self.turn_s == 0.0:
            return None
        due = self.sent_at + self.turn_s
        return due if due - self.piece_s <= now < due else None


class IdleWork:
    def __init__(self, transport: Transport, *work: Callable[[], bool], clock=time.monotonic,
                 wake: Wake | None = None):
        self._t = transport
        self._work = work
        self._clock = clock
        self._wake = wake
        self.datagrams = transport.datagrams
        self.due = InputDue()

    def send(self, data: bytes) -> None:
        self._t.send(data)
        self.due.sent(self._clock())

    def recv(self, timeout_s: float | None) -> bytes:
        data = self._recv(timeout_s)
        if data:
            self.due.received(self._clock())
        return data

    def _recv(self, timeout_s: float | None) -> bytes:
        recv = self._t.recv
        data = recv(0.0)
        if data:
            return data
        deadline = None if timeout_s is None else self._clock() + timeout_s
        while True:
            data, late = self._work_until_input(deadline)
            if data or late:
                return data
            held = None if timeout_s == 0.0 else self.due.held_until(self._clock())
            if held is None:
                break
            # Work is left but held back: wait for the input alone until it is due, then work again.
            data = recv(max(0.0, (held if deadline is None else min(held, deadline)) - self._clock()))
            if data:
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
            held = self.due.held_until(now)
            if held is not None:  # the input is due: watch it alone until then
                fds, due_s = [], held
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
        recv, clock, due = self._t.recv, self._clock, self.due
        while not due.holds(clock()) and self._one_piece():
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
            t0 = self._clock()
            for work in self._work:
                did = work() or did
            if did:
                self.due.piece(self._clock() - t0)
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
