"""The emulator's pieces in-process: the pty end, the paced line pair around it, the serial budget check."""

from __future__ import annotations

import copy
import os
import time

import pytest

from fcstack.transport import open_link
from fcstack.transport.errors import LinkClosed, LinkError
from firmware_bridge.contract import BudgetError
from firmware_bridge.line import SerialLine
from firmware_bridge.paced_link import PacedLink, _Direction
from firmware_bridge.pty_link import PtyLink
from firmware_bridge.serial_budget import serial_link_budget

BAUD = 9600  # 960 bytes/s: a 96-byte chunk takes 100 ms, easy to see on a wall clock
CHUNK = bytes(range(96))
CHUNK_S = len(CHUNK) / (BAUD / 10)


@pytest.fixture()
def pty_pair():
    board_end = PtyLink()
    companion_end = open_link(f"{board_end.device},{BAUD}")
    yield board_end, companion_end
    companion_end.close()
    board_end.close()


def _paced(inner, baud=BAUD, **faults) -> PacedLink:
    return PacedLink(inner, SerialLine(baud, seed=1, **faults), SerialLine(baud, seed=2, **faults), BAUD)


def _pump_until(link: PacedLink, companion, n: int, timeout_s: float = 2.0) -> tuple[bytes, float]:
    """Drive the paced link until the companion has read n bytes; (bytes, time of the last byte)."""
    got = b""
    end = time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < end:
        link.recv(0.002)
        got += companion.recv(0.0)
    return got, time.monotonic()


def test_pty_carries_bytes_unaltered_both_ways(pty_pair):
    board_end, companion_end = pty_pair
    raw = bytes(range(256)) * 4  # every byte value: raw mode must not translate CR/LF, ^C, ^S...
    board_end.send(raw)
    got = b""
    while len(got) < len(raw):
        got += companion_end.recv(1.0)
    assert got == raw
    companion_end.send(raw)
    got = b""
    while len(got) < len(raw):
        got += board_end.recv(1.0)
    assert got == raw


def test_pty_survives_the_companion_closing_and_reopening(pty_pair):
    board_end, companion_end = pty_pair
    companion_end.close()
    assert board_end.recv(0.05) == b""  # no hang-up while this end holds the slave
    board_end.send(b"lost")  # nobody listening: a UART just loses it
    again = open_link(f"{board_end.device},{BAUD}")
    try:
        again.send(b"hello")
        assert board_end.recv(1.0) == b"hello"
    finally:
        again.close()


def test_companion_sees_the_board_end_close_as_link_closed(pty_pair):
    board_end, companion_end = pty_pair
    board_end.close()
    with pytest.raises(LinkClosed):
        companion_end.recv(1.0)


def test_board_never_blocks_on_a_companion_that_does_not_read(pty_pair):
    board_end, _ = pty_pair
    t0 = time.monotonic()
    for _ in range(200):
        board_end.send(bytes(4096))
    assert time.monotonic() - t0 < 1.0
    assert board_end.bytes_unread > 0
    assert 1 <= board_end.writes_cut <= 200


def test_down_line_delivers_at_the_baud_rate(pty_pair):
    board_end, companion_end = pty_pair
    link = _paced(board_end)
    t0 = time.monotonic()
    link.send(CHUNK)
    assert companion_end.recv(0.05) == b""  # still on the wire
    got, t_done = _pump_until(link, companion_end, len(CHUNK))
    assert got == CHUNK
    assert CHUNK_S - 0.002 <= t_done - t0 <= CHUNK_S + 0.03


def test_down_line_queues_back_to_back_writes(pty_pair):
    board_end, companion_end = pty_pair
    link = _paced(board_end)
    t0 = time.monotonic()
    link.send(CHUNK)
    link.send(CHUNK)
    first, t1 = _pump_until(link, companion_end, len(CHUNK))
    second, t2 = _pump_until(link, companion_end, len(CHUNK))
    assert first + second == CHUNK + CHUNK
    assert t1 - t0 < 1.5 * CHUNK_S  # the first chunk arrives on its own, not with the queue
    assert 2 * CHUNK_S - 0.002 <= t2 - t0 <= 2 * CHUNK_S + 0.03
    down = link.summary()["down"]
    assert down["bytes"] == 2 * len(CHUNK)
    assert down["max_queue_delay_ms"] == pytest.approx(CHUNK_S * 1e3, abs=2.0)
    assert down["latency_max_ms"] == pytest.approx(2 * CHUNK_S * 1e3, abs=2.0)


def test_up_line_delivers_at_the_baud_rate(pty_pair):
    board_end, companion_end = pty_pair
    link = _paced(board_end)
    t0 = time.monotonic()
    companion_end.send(CHUNK)
    got = b""
    while len(got) < len(CHUNK) and time.monotonic() - t0 < 2.0:
        got += link.recv(0.5)
    t_done = time.monotonic()
    assert got == CHUNK
    assert CHUNK_S - 0.002 <= t_done - t0 <= CHUNK_S + 0.03


def test_recv_times_out_on_a_quiet_line(pty_pair):
    board_end, _ = pty_pair
    link = _paced(board_end)
    t0 = time.monotonic()
    assert link.recv(0.05) == b""
    assert 0.045 <= time.monotonic() - t0 < 0.5  # a timeout, not a speed: the bound only catches a hang


def test_faults_are_applied_and_counted(pty_pair):
    board_end, companion_end = pty_pair
    link = _paced(board_end, baud=10**7, bit_error_rate=0.01, drop_rate=0.01)
    data = bytes(2000)
    link.send(data)
    link.drain(1.0)
    got = b""
    while chunk := companion_end.recv(0.1):
        got += chunk
    down = link.summary()["down"]
    assert down["bits_flipped"] > 0 and down["bytes_dropped"] > 0
    assert len(got) == len(data) - down["bytes_dropped"]
    assert sum(bin(b).count("1") for b in got) <= down["bits_flipped"]


def test_drain_delivers_what_is_still_on_the_line(pty_pair):
    board_end, companion_end = pty_pair
    link = _paced(board_end)
    link.send(CHUNK)
    link.drain(1.0)
    assert companion_end.recv(0.5) == CHUNK


def test_arrival_estimates_stay_exact_across_a_stall():
    """Each chunk's predicted arrival is the moment the line releases its last byte, stall or not."""
    d = _Direction(SerialLine(BAUD, stall_ms=50.0))
    bt = 10 / BAUD
    for i in range(4):
        d.write(bytes(10 + i), 0.0)
    d.stall(15.5 * bt)  # inside the second chunk
    d.write(bytes(7), 16 * bt)
    now = 16 * bt
    assert d.ends[0][0] == pytest.approx(10 * bt)  # finished before the stall: untouched
    released = now
    for end_s, pos in list(d.ends)[1:]:
        assert end_s > released
        probe = copy.deepcopy(d)
        probe.read(end_s - 1e-6)
        assert probe.written - probe.line.pending_bytes < pos
        probe.read(end_s + 1e-9)
        assert probe.written - probe.line.pending_bytes >= pos
        released = end_s
    assert released == pytest.approx(d.line.idle_at_s)
    assert released > 0.05  # the hold is in there


def test_stalls_hold_the_line(pty_pair):
    board_end, companion_end = pty_pair
    link = PacedLink(board_end, SerialLine(BAUD, stall_ms=80.0), SerialLine(BAUD, stall_ms=80.0), BAUD,
                     stall_every_s=0.15)
    t0 = time.monotonic()
    time.sleep(0.155)
    link.send(CHUNK)  # the stall due at 0.15 s holds it first
    got, t_done = _pump_until(link, companion_end, len(CHUNK))
    assert got == CHUNK
    assert t_done - t0 >= 0.155 + 0.08 + CHUNK_S - 0.005
    assert link.summary()["stalls"] >= 1


def test_pty_link_reports_its_device():
    link = PtyLink()
    try:
        assert os.path.exists(link.device) and link.name == link.device
    finally:
        link.close()
    with pytest.raises(LinkClosed):
        link.recv(0.0)


# --- the serial budget ---------------------------------------------------------------------------------


def test_budget_accepts_the_default_rate_and_refuses_1000_hz():
    budget = serial_link_budget("/dev/ttyUSB0,921600", 250, signing=False)
    assert budget is not None and budget.down_fraction < 0.3
    assert serial_link_budget("/dev/ttyUSB0,921600", 500, signing=True).down_fraction < 0.8
    with pytest.raises(BudgetError, match="board->companion"):
        serial_link_budget("/dev/ttyUSB0,921600", 1000, signing=False)
    with pytest.raises(BudgetError, match="115200 baud"):
        serial_link_budget("/dev/ttyUSB0,115200", 250, signing=False)
    assert serial_link_budget("udpout:127.0.0.1:14560", 1000, signing=False) is None
    with pytest.raises(LinkError, match="baud rate 'fast'"):
        serial_link_budget("/dev/ttyUSB0,fast", 250, signing=False)


def test_open_link_errors_are_one_line():
    with pytest.raises(LinkError, match="no such device") as e:
        open_link("/dev/does-not-exist,921600")
    assert "\n" not in str(e.value)
