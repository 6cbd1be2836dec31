"""The one loop for every transport: wait for bytes or the next deadline, feed the machine, send its output.

``machine`` is a ``Companion`` or a ``BoardCore``: a sans-I/O ``Machine``. The clock is injected
(monotonic by default) so tests can drive the loop; the loop measures latency from bytes in to answer
out and the sample inter-arrival times.
"""

from __future__ import annotations

import gc
import math
import time
from typing import Protocol

from fcstack.core.interrupts import hold, release
from fcstack.core.stats import Window, percentile


class Machine(Protocol):
    outbox: list[bytes]  # what to send, emptied by the loop

    @property
    def peer_ok(self) -> bool:
        """True once the peer completed its handshake (and until the machine lets it go)."""

    @property
    def done(self) -> bool: ...

    @property
    def answered(self) -> bool:
        """True when the last ``receive`` answered a sample (the loop measures its latency)."""

    def receive(self, data: bytes, now_s: float) -> None: ...

    def poll(self, now_s: float) -> float:
        """Do what is due at ``now_s``; return the time of the next thing due."""

    def after_send(self) -> None:
        """What the machine does once the answer to a ``receive`` is sent (the companion records its step)."""


class Transport(Protocol):
    def send(self, data: bytes) -> None: ...

    def recv(self, timeout_s: float | None) -> bytes: ...

    def bind_sender(self) -> None:
        """Serve only the sender of the last datagram (a no-op for links with one peer)."""

    def release_peer(self) -> None: ...


class LoopStats:
    """Latency (bytes in -> answer sent) and the intervals between answered samples, in bounded windows."""

    __slots__ = ("latency_s", "interval_s", "last_arrival_s")

    def __init__(self, window: int = 65536) -> None:
        self.latency_s = Window(window)
        self.interval_s = Window(window)
        self.last_arrival_s: float | None = None

    def answered(self, t_in: float, latency_s: float) -> None:
        self.latency_s.add(latency_s)
        if self.last_arrival_s is not None:
            self.interval_s.add(t_in - self.last_arrival_s)
        self.last_arrival_s = t_in


def timing_summary(stats: LoopStats, period_s: float | None) -> dict:
    lat = stats.latency_s
    n = len(lat)
    out = {"latency_us": {"p50": lat.percentile(50) * 1e6, "p99": lat.percentile(99) * 1e6,
                          "mean": math.fsum(lat.values) / n * 1e6 if n else float("nan"),
                          "max": lat.max * 1e6 if n else float("nan"), "n": n}}
    if len(stats.interval_s) > 1:  # in lockstep, one whole turn of the two ends: the answer, then the wait
        out["interval_us"] = {"mean": math.fsum(stats.interval_s.values) / len(stats.interval_s) * 1e6}
    if period_s and len(stats.interval_s) > 1:
        jit = [abs(x - period_s) * 1e6 for x in stats.interval_s.values]
        out["period_jitter_us"] = {"p50": percentile(jit, 50), "p99": percentile(jit, 99), "max": max(jit)}
    return out


class Spin:
    """How long to poll before blocking: the full ``max_s`` while the answer comes within it, halved after
    each miss, none once it keeps missing (then, every ``PROBE_EVERY`` waits, one probe at full length)."""

    PROBE_EVERY = 64

    __slots__ = ("max_s", "cur_s", "_waits")

    def __init__(self, max_s: float) -> None:
        self.max_s = self.cur_s = max_s
        self._waits = 0

    def budget_s(self) -> float:
        if self.cur_s > 0.0 or self.max_s == 0.0:
            return self.cur_s
        self._waits += 1
        if self._waits >= self.PROBE_EVERY:
            self._waits = 0
            return self.max_s
        return 0.0

    def result(self, hit: bool) -> None:
        if hit:
            self.cur_s = self.max_s
        else:
            self.cur_s = self.cur_s / 2.0 if self.cur_s > self.max_s / 16.0 else 0.0


def run(transport: Transport, machine: Machine, clock=time.monotonic, raw_tap=None, stats: LoopStats | None = None,
        spin_s: float = 0.0, wake_early_s: float = 0.0) -> None:
    """Run until ``machine.done``. ``LinkClosed`` from the transport propagates to the caller.

    ``spin_s``: poll without sleeping for up to this long before blocking. In lockstep the two ends
    hand the turn back and forth every period, and waking a sleeping process costs more than the
    work of a period; spinning briefly keeps both awake while each end has a core of its own. The spin
    adapts (``Spin``): when the answer keeps not coming within it, as when the two ends share one core and
    the spinner only holds the core the other end needs, it shrinks to nothing and the loop blocks at once.
    ``wake_early_s``: sleep only until this long before a deadline and poll the rest, so a paced
    sender (the real-time board) starts its period on time instead of a scheduler wake-up late.
    """
    stats = stats if stats is not None else LoopStats()
    spin = Spin(spin_s)
    # Everything alive at start-up (code, tables, parameters) is moved out of the collector's reach, so a
    # full collection during the flight walks only what the flight itself allocates.
    gc.collect()
    gc.freeze()
    out = machine.outbox
    send = transport.send
    after_send = machine.after_send

    def flush(now: float, rx: bytes | None = None) -> float:
        """Send the outbox, then hand what went (after ``rx``, the datagram it answers) to the raw tap, so
        the log's work comes after the answer is out. Returns when the last datagram had gone."""
        sent = 0
        try:
            for data in out:
                send(data)
                sent += 1
            return clock()
        finally:
            if raw_tap is not None:
                if rx is not None:
                    raw_tap("rx", now, rx)
                for i in range(sent):
                    raw_tap("tx", now, out[i])
            del out[:sent]

    def follow_peer() -> bool:
        (transport.bind_sender if machine.peer_ok else transport.release_peer)()
        return machine.peer_ok

    bound = False
    # Each turn's work (the poll, a received datagram's step and its answer) is held against stop signals
    # (``fcstack.core.interrupts``): a Ctrl-C lands while the loop waits, or right after the turn's work.
    try:
        while not machine.done:
            hold()
            try:
                now = clock()
                deadline = machine.poll(now)
                if machine.peer_ok is not bound:
                    bound = follow_peer()
                if out:
                    flush(now)
            finally:
                release()
            if machine.done:
                break
            data = b""
            budget = spin.budget_s()
            if budget > 0.0:
                t_end = min(deadline, clock() + budget)
                while not data and clock() < t_end:
                    data = transport.recv(0.0)
                spin.result(bool(data))
            if not data and wake_early_s > 0.0:
                data = transport.recv(max(0.0, deadline - wake_early_s - clock()))
                while not data and clock() < deadline:
                    data = transport.recv(0.0)
            if not data:
                data = transport.recv(max(0.0, deadline - clock()))
            if not data:
                continue
            hold()
            try:
                t_in = clock()
                tapped = False
                try:
                    machine.receive(data, t_in)
                    if machine.peer_ok is not bound:
                        # Bound to the sender of the datagram that completed the handshake, before any answer.
                        bound = follow_peer()
                    if out:
                        tapped = True
                        t_sent = flush(t_in, data)
                        if machine.answered:
                            stats.answered(t_in, t_sent - t_in)
                finally:
                    if not tapped and raw_tap is not None:  # also a datagram the machine failed on
                        raw_tap("rx", t_in, data)
                after_send()
            finally:
                release()
    finally:
        hold()
        try:
            after_send()  # the last step's record
        finally:
            try:
                if out:
                    try:
                        flush(clock())
                    except Exception:  # noqa: BLE001 - the link may be gone; nothing more can be sent
                        out.clear()
            finally:
                release()
