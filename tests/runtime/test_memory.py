"""Memory stays flat over a long flight: every record the machines and the loop keep is bounded."""

from __future__ import annotations

import os

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.companion import Companion
from fcstack.runtime.loop import LoopStats
from fcstack.trajectory import make_reference
from sitl.board import BoardCore

TICK_S = 0.004
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE


def test_a_long_lockstep_hover_keeps_memory_flat_after_warm_up():
    vehicle, gains, scenario = load_vehicle(), load_gains(), load_scenario("hover")
    duration_s = 60.0
    board = BoardCore(vehicle, scenario, True, 0.0, duration_s + 5.0,
                      codec=MavlinkCodec(*BOARD, peer=COMPANION, datagrams=True))
    comp = Companion(TlcController(vehicle, gains, 250), make_reference(scenario.trajectory), duration_s, 0.0,
                     vehicle.omega_max_rad_s, MavlinkCodec(*COMPANION, peer=BOARD, datagrams=True))
    stats = LoopStats(window=4096)  # the loop's own statistics, fed as the loop feeds them
    t, marks = 0.0, {}
    while not comp.done and t < duration_s + 10.0:
        board.poll(t)
        comp.poll(t)
        while board.outbox or comp.outbox:
            for d in board.outbox:
                comp.receive(d, t)
                if comp.answered:
                    stats.answered(t, 1e-4)
            board.outbox.clear()
            for d in comp.outbox:
                board.receive(d, t)
            comp.outbox.clear()
        sim_s = board.world.t_s
        for mark in (10.0, duration_s - 1.0):
            if mark not in marks and sim_s >= mark:
                marks[mark] = rss_bytes()
        t += TICK_S
    assert comp.exit_code == 0, comp.reason
    assert len(stats.latency_s) > 14000 and len(stats.latency_s.values) == 4096
    growth = marks[duration_s - 1.0] - marks[10.0]
    print(f"resident memory growth from 10 s to {duration_s - 1:g} s simulated: {growth / 1024:.0f} KiB")
    assert growth < 1024 * 1024, growth  # before the bounds: about 135 bytes a period, 2 MB over this flight
