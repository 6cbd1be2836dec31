"""The serial line model: rate, queueing latency, corruption statistics, stalls, determinism."""

from __future__ import annotations

import math
import random

import pytest

from firmware_bridge.line import LineError, SerialLine

BAUD = 921600  # 92160 B/s in 8N1


def _payload(n: int, seed: int = 7) -> bytes:
    return random.Random(seed).randbytes(n)


def test_carries_9216_bytes_in_a_tenth_of_a_second_and_not_more():
    line = SerialLine(BAUD)
    data = _payload(20000)
    line.write(data, 0.0)
    got = line.read(0.1)
    assert got == data[:9216]
    assert line.read(0.1 + 0.99 / 92160) == b""  # the next byte's last bit is not in yet
    assert line.read(0.1 + 1.0 / 92160) == data[9216:9217]
    assert line.pending_bytes == 20000 - 9217


def test_each_byte_arrives_when_its_last_bit_does():
    line = SerialLine(BAUD)
    line.write(b"abc", 1.0)
    byte_s = 10 / BAUD
    assert line.read(1.0 + 0.999 * byte_s) == b""
    assert line.read(1.0 + byte_s) == b"a"
    assert line.read(1.0 + 3 * byte_s) == b"bc"
    assert line.idle_at_s == pytest.approx(1.0 + 3 * byte_s)


def _message_latencies(offered_bytes_s: float, n: int = 200, size: int = 40) -> list[float]:
    """Send `size`-byte messages at the offered load, polling every microsecond; each one's latency."""
    line = SerialLine(BAUD)
    period_s = size / offered_bytes_s
    latencies: list[float] = []
    sent = received = step = 0
    while len(latencies) < n:
        t = step * 1e-6
        while sent < n and sent * period_s <= t:
            line.write(bytes(size), sent * period_s)  # at its own time, never before the last read
            sent += 1
        received += len(line.read(t))
        while len(latencies) < n and received >= (len(latencies) + 1) * size:
            latencies.append(t - len(latencies) * period_s)
        step += 1
    return latencies


def test_latency_stays_flat_under_capacity_and_grows_beyond_it():
    wire_s = 40 / 92160
    under = _message_latencies(0.5 * 92160)
    assert max(under) == pytest.approx(wire_s, abs=1.5e-6)
    assert min(under) == pytest.approx(wire_s, abs=1.5e-6)
    over = _message_latencies(1.25 * 92160)
    # Each message queues behind the last: the backlog grows by (1 - 1/1.25) of a wire time per message.
    growth = (over[-1] - over[0]) / (len(over) - 1)
    assert growth == pytest.approx(0.2 * wire_s, rel=0.02)
    assert over[-1] > 35 * wire_s


def test_bit_error_rate_matches_its_setting():
    ber = 1e-3
    data = _payload(125_000)  # 1e6 bits: expect 1000 flips, sd 32
    line = SerialLine(BAUD, bit_error_rate=ber, seed=3)
    line.write(data, 0.0)
    got = line.read(10.0)
    assert len(got) == len(data)
    flips = sum((a ^ b).bit_count() for a, b in zip(data, got))
    assert flips == line.bits_flipped
    assert abs(flips - 1000) < 5 * math.sqrt(1000)


def test_drop_rate_matches_its_setting():
    data = bytes(200_000)
    line = SerialLine(BAUD, drop_rate=0.01, seed=4)
    line.write(data, 0.0)
    got = line.read(10.0)
    lost = len(data) - len(got)
    assert lost == line.bytes_dropped
    assert abs(lost - 2000) < 5 * math.sqrt(2000)


def test_dropped_bytes_still_take_their_time_on_the_wire():
    line = SerialLine(BAUD, drop_rate=0.5, seed=1)
    line.write(bytes(1000), 0.0)
    assert line.idle_at_s == pytest.approx(1000 / 92160)
    assert len(line.read(500 / 92160)) < 500
    assert line.read(1.0) != b""
    assert line.pending_bytes == 0


def test_same_seed_same_output_whatever_the_chunking():
    data = _payload(50_000)

    def run(seed: int, chunk: int) -> bytes:
        line = SerialLine(BAUD, bit_error_rate=1e-3, drop_rate=1e-3, seed=seed)
        out = bytearray()
        for i in range(0, len(data), chunk):
            t = i / 92160
            line.write(data[i : i + chunk], t)
            out += line.read(t)
        out += line.read(100.0)
        return bytes(out)

    assert run(5, 40) == run(5, 40) == run(5, 997)
    assert run(5, 40) != run(6, 40)
    assert run(5, 40) != data


def test_stall_holds_bytes_not_yet_started():
    byte_s = 10 / BAUD
    line = SerialLine(BAUD)
    line.write(b"0123456789", 0.0)
    line.stall(2.5 * byte_s, ms=1.0)  # byte 2 is on the wire and completes, 3.. wait
    assert line.read(3 * byte_s) == b"012"
    assert line.read(2.5 * byte_s + 1e-3) == b""
    assert line.read(2.5 * byte_s + 1e-3 + byte_s) == b"3"
    line.write(b"ab", 2.5 * byte_s + 1e-3 + byte_s)  # queues behind the rest
    assert line.read(1.0) == b"456789ab"


def test_stall_on_an_idle_line_delays_the_next_write_and_uses_the_default_length():
    line = SerialLine(BAUD, stall_ms=16.0)
    line.stall(0.0)
    line.write(b"x", 0.010)
    assert line.read(0.016) == b""
    assert line.read(0.016 + 10 / BAUD) == b"x"
    # Overlapping holds end at the later one, they do not add up.
    line.stall(0.020, ms=10.0)
    line.stall(0.025, ms=10.0)
    line.write(b"y", 0.026)
    assert line.idle_at_s == pytest.approx(0.035 + 10 / BAUD)


def test_refuses_bad_settings_and_time_going_backwards():
    with pytest.raises(LineError, match="baud"):
        SerialLine(0)
    with pytest.raises(LineError, match="bit_error_rate"):
        SerialLine(BAUD, bit_error_rate=1.5)
    with pytest.raises(LineError, match="drop_rate"):
        SerialLine(BAUD, drop_rate=-0.1)
    line = SerialLine(BAUD)
    line.read(1.0)
    with pytest.raises(LineError, match="backwards"):
        line.write(b"x", 0.5)
