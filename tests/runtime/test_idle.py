"""Idle work is held back just before the input is due, and only then: it is delayed, never starved."""

from __future__ import annotations

import pytest

from fcstack.runtime.idle import IdleWork, InputDue

US = 1e-6


def _learnt(turn_us: float, piece_us: float) -> InputDue:
    due = InputDue()
    due.sent(0.0)
    due.received(turn_us * US)
    due.sent((turn_us + 80.0) * US)  # the answer to that input: a new turn starts
    due.piece(piece_us * US)
    return due


def test_turn_is_from_the_first_send_after_an_input_to_the_last_input_before_the_next_send():
    due = InputDue()
    due.sent(0.0)
    due.sent(5 * US)  # a second datagram of the same answer (a heartbeat) does not start a turn
    due.received(30 * US)  # another datagram of the peer's turn (the rotor speeds)...
    due.received(100 * US)  # ... and the sample that ends it
    due.sent(180 * US)
    assert due.turn_s == pytest.approx(100 * US)
    assert due.sent_at == pytest.approx(180 * US) and due.input_at is None


def test_turn_estimate_falls_faster_than_it_rises():
    due = _learnt(100.0, 20.0)
    t = due.sent_at
    due.received(t + 60 * US)  # a shorter turn
    due.sent(t + 100 * US)
    fell = 100.0 - due.turn_s / US
    t = due.sent_at
    due.received(t + due.turn_s + 40 * US)  # a longer one, as much longer
    rose_from = due.turn_s
    due.sent(t + 200 * US)
    rose = (due.turn_s - rose_from) / US
    assert fell == pytest.approx(40.0 * InputDue.FALL)
    assert rose == pytest.approx(40.0 * InputDue.RISE)
    assert fell > rose > 0.0


def test_window_is_one_piece_long_and_ends_when_the_input_is_due():
    due = _learnt(100.0, 30.0)
    t0 = due.sent_at
    assert not due.holds(t0 + 60 * US)  # a piece started now ends before the input
    assert due.held_until(t0 + 75 * US) == pytest.approx(t0 + 100 * US)
    assert not due.holds(t0 + 100 * US)  # the input is late: work goes on


def test_a_rare_long_piece_does_not_hold_back_the_turns_after_it():
    due = _learnt(100.0, 20.0)
    due.piece(2e-3)  # a flush: a compressed chunk written out
    assert due.piece_s == pytest.approx((20.0 + InputDue.PIECE * 20.0) * US)


def test_nothing_is_held_before_a_turn_was_seen():
    due = InputDue()
    assert not due.holds(0.0)
    due.sent(0.0)
    due.piece(30 * US)
    assert not due.holds(0.0) and not due.holds(1.0)


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class _Link:
    datagrams = True

    def __init__(self, clock: _Clock, arrive_at: list[float]):
        self.clock, self.arrive_at = clock, list(arrive_at)
        self.blocked = []  # the timeouts of recv calls that waited

    def recv(self, timeout_s):
        if timeout_s:
            self.blocked.append(timeout_s)
            self.clock.t += timeout_s  # nothing arrives within it (see arrive_at)
        if self.arrive_at and self.clock.t >= self.arrive_at[0]:
            self.arrive_at.pop(0)
            return b"sample"
        return b""

    def send(self, data):
        pass


def _after_a_turn(clock: _Clock, work, arrive_at=()) -> tuple[_Link, IdleWork]:
    """Idle work that learnt a turn of 100 us and pieces of 30 us; its next turn starts at 200 us."""
    link = _Link(clock, list(arrive_at))
    idle = IdleWork(link, work, clock=clock)
    idle.due.sent(0.0)
    idle.due.received(100 * US)
    clock.t = 200 * US
    idle.send(b"answer")
    idle.due.piece(30 * US)
    return link, idle


def test_idle_work_holds_back_near_the_input_and_resumes_once_it_is_late():
    clock = _Clock()
    pieces = []

    def work():  # each piece costs 30 us of the fake clock
        clock.t += 30 * US
        pieces.append(clock.t)
        return True

    link, idle = _after_a_turn(clock, work)
    # A spinning loop (recv(0.0)): pieces while they end before 300 us, then polls only.
    while clock.t < 300 * US - 1e-12:
        before = len(pieces)
        assert idle.recv(0.0) == b""
        if len(pieces) == before:
            clock.t += 1 * US  # a poll
    assert pieces and max(pieces) <= 300 * US + 1e-12  # no piece ran into the due instant
    assert min(300 * US - p for p in pieces) < 30 * US  # ... and the work went on until a piece before it
    # The input is late: work is no longer held back.
    n = len(pieces)
    assert idle.recv(0.0) == b"" and len(pieces) == n + 1


def test_idle_work_waits_for_the_input_alone_in_the_window_then_works_again():
    clock = _Clock()
    done = []

    def work():
        if len(done) >= 10:
            return False
        clock.t += 30 * US
        done.append(clock.t)
        return True

    link, idle = _after_a_turn(clock, work)
    assert idle.recv(0.01) == b""  # a blocking wait: the window is waited out, then the rest of the work
    assert len(done) == 10  # all of it: held back, not dropped
    assert link.blocked and link.blocked[0] <= 30 * US + 1e-12  # the first wait ended at the due instant
    assert not any(200 * US + 70 * US < p - 30 * US < 300 * US for p in done)  # none started in the window


def test_input_in_the_window_is_returned_at_once():
    clock = _Clock()
    link, idle = _after_a_turn(clock, lambda: True, arrive_at=[280 * US])
    clock.t = 280 * US  # in the window: the sample is there
    assert idle.recv(0.01) == b"sample"
    assert idle.due.input_at == pytest.approx(280 * US)
