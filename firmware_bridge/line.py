"""A seeded model of one direction of a UART line (8N1): rate, queueing, bit errors, drops, stalls.

Pure: no I/O and no clock of its own; the caller passes ``now_s`` (never decreasing) to every call.
Bytes go out back to back at baud/10 bytes per second; a byte is readable once its last bit has arrived.
Corruption is drawn per position in the byte stream, so the output depends on the seed and the bytes
written, not on how the writes were chunked.
"""

from __future__ import annotations

import math
import random
from collections import deque

from firmware_bridge.contract import UART_BITS_PER_BYTE

# Slack on arrival times so that a byte due exactly at now_s is not lost to float rounding.
_EPS_BYTES = 1e-6


def _gap(rng: random.Random, log1m_p: float) -> int:
    """Positions to the next event of a Bernoulli stream (a geometric draw); never for p = 0."""
    if log1m_p == 0.0:
        return 1 << 62
    return int(math.log(1.0 - rng.random()) / log1m_p)


class LineError(ValueError):
    """A line set up or driven outside what the model allows."""


class SerialLine:
    """One direction of a serial line; call ``write`` at the sender and ``read`` at the receiver.

    ``bit_error_rate`` flips each data bit with that probability, ``drop_rate`` loses each byte with that
    probability (it still takes its time on the wire), ``stall_ms`` is the hold of ``stall(now_s)``.
    """

    def __init__(
        self,
        baud: int,
        bit_error_rate: float = 0.0,
        drop_rate: float = 0.0,
        stall_ms: float = 0.0,
        seed: int = 0,
    ) -> None:
        if not baud > 0:
            raise LineError(f"baud must be positive, got {baud!r}")
        for name, p in (("bit_error_rate", bit_error_rate), ("drop_rate", drop_rate)):
            if not 0.0 <= p < 1.0:
                raise LineError(f"{name} must be in [0, 1), got {p!r}")
        if not stall_ms >= 0:
            raise LineError(f"stall_ms must be zero or positive, got {stall_ms!r}")
        self.byte_rate = baud / UART_BITS_PER_BYTE
        self._byte_time_s = 1.0 / self.byte_rate
        self._stall_s = stall_ms / 1000.0
        # One generator per kind of fault, so that neither stream depends on how the writes interleave.
        self._flip_rng = random.Random(f"{seed}:bits")
        self._drop_rng = random.Random(f"{seed}:drops")
        self._log1m_ber = math.log1p(-bit_error_rate) if bit_error_rate > 0 else 0.0
        self._log1m_drop = math.log1p(-drop_rate) if drop_rate > 0 else 0.0
        self._next_flip_bit = _gap(self._flip_rng, self._log1m_ber)
        self._next_drop_byte = _gap(self._drop_rng, self._log1m_drop)
        self._written = 0  # bytes ever written: the stream position of the next write
        self._buf = bytearray()  # bytes written and not yet read, after bit flips
        self._buf_pos = 0  # stream position of _buf[0]
        self._drops: deque[int] = deque()  # stream positions to be lost, ascending
        # Runs of back-to-back bytes in stream order: [start of the run's first byte, bytes in the run,
        # bytes of it already read]; times stay anchored at the run's start so they do not drift.
        self._runs: deque[list] = deque()
        self._held_until_s = 0.0
        self._now_s = 0.0
        self.bytes_dropped = 0
        self.bits_flipped = 0

    def _advance(self, now_s: float) -> None:
        if now_s < self._now_s:
            raise LineError(f"time went backwards: {now_s!r} s after {self._now_s!r} s")
        self._now_s = now_s

    @property
    def pending_bytes(self) -> int:
        """Bytes written and not yet read (in flight or queued), dropped ones included."""
        return len(self._buf)

    @property
    def idle_at_s(self) -> float:
        """When the last byte written so far will have arrived, unless a later stall holds it."""
        if not self._runs:
            return self._now_s
        start_s, count, _ = self._runs[-1]
        return start_s + count * self._byte_time_s

    def write(self, data: bytes, now_s: float) -> None:
        """Queue ``data`` behind what the line is still sending."""
        self._advance(now_s)
        n = len(data)
        if n == 0:
            return
        start = self._written
        chunk = bytearray(data)
        while self._next_flip_bit < 8 * (start + n):
            bit = self._next_flip_bit - 8 * start
            chunk[bit >> 3] ^= 1 << (bit & 7)
            self.bits_flipped += 1
            self._next_flip_bit += 1 + _gap(self._flip_rng, self._log1m_ber)
        while self._next_drop_byte < start + n:
            self._drops.append(self._next_drop_byte)
            self.bytes_dropped += 1
            self._next_drop_byte += 1 + _gap(self._drop_rng, self._log1m_drop)
        self._buf += chunk
        self._written += n
        start_s = max(now_s, self.idle_at_s, self._held_until_s)
        last = self._runs[-1] if self._runs else None
        if last is not None and abs(last[0] + last[1] * self._byte_time_s - start_s) < 1e-12:
            last[1] += n
        else:
            self._runs.append([start_s, n, 0])

    def stall(self, now_s: float, ms: float | None = None) -> None:
        """Hold the line from ``now_s`` for ``ms`` (default: the line's ``stall_ms``).

        A byte already on the wire completes; every byte not yet started waits for the hold to end.
        """
        self._advance(now_s)
        hold_s = self._stall_s if ms is None else ms / 1000.0
        if not hold_s >= 0:
            raise LineError(f"stall must be zero or positive, got {ms!r} ms")
        self._held_until_s = max(self._held_until_s, now_s + hold_s)
        # Bytes that started before now_s keep their times; the rest become one run after the hold.
        kept: deque[list] = deque()
        deferred = 0
        for start_s, count, released in self._runs:
            if deferred:
                deferred += count - released
                continue
            started = min(count, max(0, math.ceil((now_s - start_s) * self.byte_rate - _EPS_BYTES)))
            if started > released:
                kept.append([start_s, started, released])
            deferred = count - max(started, released)
        if deferred:
            kept.append([self._held_until_s, deferred, 0])
        self._runs = kept

    def read(self, now_s: float) -> bytes:
        """Bytes whose last bit has arrived by ``now_s``, less the ones the line dropped."""
        self._advance(now_s)
        arrived = 0
        while self._runs:
            run = self._runs[0]
            start_s, count, released = run
            done = min(count, int((now_s - start_s) * self.byte_rate + _EPS_BYTES))
            if done <= released:
                break
            arrived += done - released
            if done < count:
                run[2] = done
                break
            self._runs.popleft()
        if arrived == 0:
            return b""
        out = self._buf[:arrived]
        end = self._buf_pos + arrived
        lost = []
        while self._drops and self._drops[0] < end:
            lost.append(self._drops.popleft() - self._buf_pos)
        if lost:
            for i in reversed(lost):
                del out[i]
        del self._buf[:arrived]
        self._buf_pos = end
        return bytes(out)
