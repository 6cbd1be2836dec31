"""A byte transport seen through two ``SerialLine`` models: baud pacing, queueing and faults each way.

``PacedLink`` wraps the board's end of a link (a pty master, a serial port) with the same
``send``/``recv`` interface, so the one loop (``fcstack.runtime.loop.run``) drives it unchanged.
Bytes the board sends go into the "down" line and reach the wire when their last bit has arrived;
bytes read from the wire go into the "up" line and reach the board the same way. ``recv`` therefore
wakes at three kinds of moments: the caller's deadline, bytes on the wire, and the arrival of a
chunk in either line (plus the scheduled stalls).

Arrival times are exact: each write's chunk ends at the line's ``idle_at_s`` just after the write,
and a stall defers every byte not yet started into one back-to-back run that ends at the new
``idle_at_s``, so chunk ends are re-anchored there. A chunk is forgotten only once the line has
released its bytes (by stream position, not by time), so an estimate that came out early costs a
second look one byte time later, never a late delivery.
"""

from __future__ import annotations

import math
import select
import time
from collections import deque
from typing import Protocol, runtime_checkable

from fcstack.core.stats import Window, percentile
from firmware_bridge.contract import UART_BITS_PER_BYTE
from firmware_bridge.line import SerialLine

_INF = math.inf


@runtime_checkable
class CountsUnread(Protocol):
    """A board end that loses what the companion does not read, and counts it (``PtyLink``)."""

    bytes_unread: int  # bytes lost because the reader's buffer was full
    writes_cut: int  # writes that lost their tail


class _Direction:
    """One line plus when each chunk written to it arrives, and what the queueing cost."""

    def __init__(self, line: SerialLine) -> None:
        self.line = line
        self.byte_time_s = 1.0 / line.byte_rate
        self.ends: deque[tuple[float, int]] = deque()  # (arrival of the chunk's last byte, stream position after it)
        self.written = 0
        self.max_queue_s = 0.0
        self.sum_queue_s = 0.0
        self.latency_s = Window()  # write -> last byte arrived, per chunk (the newest, bounded)

    def write(self, data: bytes, now_s: float) -> None:
        line = self.line
        line.write(data, now_s)
        n = len(data)
        self.written += n
        end_s = line.idle_at_s
        self.ends.append((end_s, self.written))
        queued_s = end_s - now_s - n * self.byte_time_s  # waiting behind earlier bytes or a stall
        if queued_s > 1e-9:  # below that it is float rounding of the arrival times
            self.sum_queue_s += queued_s
            if queued_s > self.max_queue_s:
                self.max_queue_s = queued_s
        self.latency_s.add(end_s - now_s)

    def read(self, now_s: float) -> bytes:
        line = self.line
        data = line.read(now_s)
        released = self.written - line.pending_bytes
        ends = self.ends
        while ends and ends[0][1] <= released:
            ends.popleft()
        return data

    def next_s(self, now_s: float) -> float:
        if not self.ends:
            return _INF
        end_s = self.ends[0][0]
        return end_s if end_s > now_s else now_s + self.byte_time_s

    def stall(self, now_s: float) -> None:
        line = self.line
        line.stall(now_s)
        idle_s, bt, total = line.idle_at_s, self.byte_time_s, self.written
        # A chunk whose last byte was already on the wire keeps its time; the others end inside the
        # deferred run, which ends at idle_at_s.
        self.ends = deque(
            (end_s, pos) if end_s < now_s + bt else (max(end_s, idle_s - (total - pos) * bt), pos)
            for end_s, pos in self.ends
        )

    def summary(self, elapsed_s: float, capacity_bytes_s: float) -> dict:
        lat_ms = [x * 1e3 for x in self.latency_s.values]
        n = len(self.latency_s)
        return {
            "bytes": self.written,
            "load": self.written / (elapsed_s * capacity_bytes_s) if elapsed_s > 0 else 0.0,
            "bits_flipped": self.line.bits_flipped,
            "bytes_dropped": self.line.bytes_dropped,
            "max_queue_delay_ms": self.max_queue_s * 1e3,
            "mean_queue_delay_ms": self.sum_queue_s * 1e3 / n if n else 0.0,
            "latency_p50_ms": percentile(lat_ms, 50),
            "latency_p99_ms": percentile(lat_ms, 99),
            "latency_max_ms": self.latency_s.max * 1e3 if n else float("nan"),
        }


class PacedLink:
    """``inner`` (the board's end of the wire) behind ``down`` (board -> wire) and ``up`` (wire -> board).

    ``baud`` is the nominal rate, for the load figures (the lines may pace at it or, in front of real
    hardware that paces by itself, far faster). ``stall_every_s``: hold both lines (each for its own
    ``stall_ms``) at that wall-clock interval from the start; ``None``: never.
    """

    def __init__(self, inner, down: SerialLine, up: SerialLine, baud: int, clock=time.monotonic,
                 stall_every_s: float | None = None) -> None:
        self.inner = inner
        self.name = inner.name
        self.down, self.up = _Direction(down), _Direction(up)
        self.capacity_bytes_s = baud / UART_BITS_PER_BYTE
        self.baud = baud
        self._clock = clock
        self.start_s = self.last_s = clock()
        self._stall_every_s = stall_every_s
        self._next_stall_s = self.start_s + stall_every_s if stall_every_s else _INF
        self.stalls = 0

    # --- the transport interface ------------------------------------------------------------------

    datagrams = False  # a serial line is a byte stream

    def bind_sender(self) -> None:
        """A serial line has one peer: nothing to bind."""

    def release_peer(self) -> None:
        """A serial line has one peer: nothing to release."""

    def send(self, data: bytes) -> None:
        now = self._clock()
        self._tick(now)
        self.down.write(data, now)
        self._deliver_down(now)

    def recv(self, timeout_s: float | None) -> bytes:
        """Bytes that reached the board within ``timeout_s`` (``None``: wait forever); ``b""`` on timeout."""
        clock = self._clock
        now = clock()
        deadline = _INF if timeout_s is None else now + timeout_s
        fd = self.inner.fileno()
        up, down = self.up, self.down
        while True:
            self._tick(now)
            self._deliver_down(now)
            data = up.read(now)
            if data:
                return data
            wake = min(deadline, up.next_s(now), down.next_s(now), self._next_stall_s)
            ready, _, _ = select.select([fd], [], [], None if wake == _INF else max(0.0, wake - now))
            got = self.inner.recv(0.0) if ready else b""
            now = clock()
            if got:
                up.write(got, now)
            elif now >= deadline:
                self.last_s = now
                return b""

    def fileno(self) -> int:
        return self.inner.fileno()

    def close(self) -> None:
        self.inner.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the rest ---------------------------------------------------------------------------------

    def next_due_s(self, now_s: float) -> float:
        """When either line next has bytes to hand over, or a stall is due (inf: nothing pending)."""
        return min(self.up.next_s(now_s), self.down.next_s(now_s), self._next_stall_s)

    def drain(self, timeout_s: float) -> None:
        """Deliver what the down line still carries (a final ACK or heartbeat), for at most ``timeout_s``."""
        clock = self._clock
        end = clock() + timeout_s
        while self.down.ends:
            now = clock()
            self._deliver_down(now)
            wake = min(end, self.down.next_s(now))
            if now >= end:
                return
            if wake > now:
                time.sleep(wake - now)

    def _deliver_down(self, now: float) -> None:
        data = self.down.read(now)
        if data:
            self.inner.send(data)
        self.last_s = now

    def _tick(self, now: float) -> None:
        if now >= self._next_stall_s:
            self.down.stall(now)
            self.up.stall(now)
            self.stalls += 1
            every = self._stall_every_s
            self._next_stall_s += every * (math.floor((now - self._next_stall_s) / every) + 1)

    def summary(self) -> dict:
        elapsed = self.last_s - self.start_s
        out = {
            "baud": self.baud,
            "down": self.down.summary(elapsed, self.capacity_bytes_s),
            "up": self.up.summary(elapsed, self.capacity_bytes_s),
            "stalls": self.stalls,
        }
        if isinstance(self.inner, CountsUnread):
            out["bytes_unread"] = self.inner.bytes_unread
            out["writes_cut"] = self.inner.writes_cut
        return out
