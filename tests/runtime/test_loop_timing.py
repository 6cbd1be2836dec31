"""Timing rules that must hold on a busy computer: the stamp bound follows the board's clock, not one late
arrival; the lockstep spin gives way when the other end shares the core."""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.companion import Companion
from fcstack.runtime.loop import LoopStats, Spin, timing_summary
from fcstack.trajectory import make_reference


def flying_companion() -> tuple[Companion, MavlinkCodec]:
    vehicle = load_vehicle()
    comp = Companion(TlcController(vehicle, load_gains(), 250), make_reference(load_scenario("hover").trajectory),
                     600.0, 0.0, vehicle.omega_max_rad_s, MavlinkCodec(*COMPANION, peer=BOARD, datagrams=True),
                     lockstep=False)
    board = MavlinkCodec(*BOARD)
    comp.receive(board.heartbeat(2, 0, 0, 0), 0.0)
    comp.poll(0.0)
    comp.receive(board.command_ack(400, mavlink.MAV_RESULT_ACCEPTED, *COMPANION), 0.0)
    return comp, board


def test_a_late_sample_then_a_board_catching_up_costs_no_genuine_sample():
    """Arrivals recorded on a loaded machine: mostly 0.3-2 ms after their stamp, now and then one 20-60 ms
    late with the samples behind it arriving at once; none of them may be refused as stamped ahead."""
    comp, board = flying_companion()
    rng = random.Random(5)
    stamp_ms = 1000
    pending = []
    for k in range(5000):
        stamp_ms += 4
        if k % 250 == 100:
            t_late = stamp_ms / 1000.0 + rng.uniform(0.02, 0.06)
            pending.append((stamp_ms, t_late))
            continue
        arrive = stamp_ms / 1000.0 + rng.uniform(0.0003, 0.002)
        if pending and arrive < pending[-1][1]:
            pending.append((stamp_ms, pending[-1][1]))  # queued behind the late one
            continue
        for s, a in [*pending, (stamp_ms, arrive)]:
            datagram = board.attitude_quaternion(s, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) + board.local_position_ned(
                s, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            comp.receive(datagram, a + 0.0001 * (s - stamp_ms) / 4)
            comp.poll(a)
        pending = []
    nav = comp.nav.counters
    assert nav.future == 0 and nav.samples == 5000
    assert comp.summary()["commands_sent"] == 5000


def test_the_spin_gives_way_when_the_answer_keeps_missing_and_comes_back_when_it_hits():
    spin = Spin(0.002)
    assert spin.budget_s() == 0.002
    for _ in range(5):
        spin.result(False)
    assert spin.budget_s() == 0.0  # blocks at once: the other end needs this core
    budgets = [spin.budget_s() for _ in range(Spin.PROBE_EVERY)]
    assert budgets.count(0.002) == 1  # one probe now and then
    spin.result(True)
    assert spin.budget_s() == 0.002
    assert Spin(0.0).budget_s() == 0.0


def test_timing_summary_splits_a_period_into_the_answer_and_the_wait():
    """The loop's figures of a lockstep period: the mean answer and the mean interval between samples, of
    which the wait is the rest (``fcstack bench``'s ``lockstep_cycle_us``)."""
    stats = LoopStats()
    t = 0.0
    for k in range(200):
        answer = 60e-6 + 20e-6 * (k % 2)  # 60 and 80 us alternately
        stats.answered(t, answer)
        t += answer + 90e-6  # then 90 us before the next sample
    s = timing_summary(stats, None)
    assert abs(s["latency_us"]["mean"] - 70.0) < 1e-6 and s["latency_us"]["n"] == 200
    # 199 intervals, from each sample to the next: 100 of 60 + 90 us and 99 of 80 + 90 us
    assert abs(s["interval_us"]["mean"] - (100 * 150.0 + 99 * 170.0) / 199) < 1e-6
    assert "period_jitter_us" not in s  # only with a period (real time)
    assert "interval_us" not in timing_summary(LoopStats(), None)
