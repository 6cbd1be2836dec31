"""``fly`` on the way out: a bug in flight stops commanding and disarms the board; nothing keeps flying."""

from __future__ import annotations

import threading
import time

from fcstack.app.fly import fly
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.loop import run
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from sitl.board import BoardCore


class BuggyController(TlcController):
    """The real controller until its 100th step, which raises as a bug would."""

    def step(self, nav, ref, t_s):
        if self.steps == 100:
            raise ZeroDivisionError("float division by zero")
        return super().step(nav, ref, t_s)


def test_an_exception_in_flight_disarms_the_board_and_fails_the_run():
    vehicle, gains, scenario = load_vehicle(), load_gains(), load_scenario("hover")
    board_link = open_link("udpin:127.0.0.1:0")
    board = BoardCore(vehicle, scenario, True, time.monotonic(), 10.0,
                      codec=MavlinkCodec(*BOARD, peer=COMPANION, datagrams=True))
    th = threading.Thread(target=run, args=(board_link, board), daemon=True)
    th.start()
    try:
        link = open_link(f"udpout:127.0.0.1:{board_link.local_address[1]}")
        out = fly(link, BuggyController(vehicle, gains, 250), make_reference(scenario.trajectory), 5.0, vehicle,
                  None, {}, {}, connect="udpout", lockstep=None, wait_s=10.0, log=None, no_log=True)
        th.join(5)
    finally:
        board_link.close()
    assert not out["ok"] and out["reason"].startswith("internal error: ZeroDivisionError: float division by zero")
    assert out["commands_sent"] == 100
    assert board.done and board.reason.startswith("disarmed by the companion"), board.reason
