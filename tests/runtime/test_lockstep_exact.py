"""Lockstep over real UDP sockets gives the in-process simulation's motor commands to the last bit."""

import threading
import time

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.taps import AppliedCommands
from fcstack.runtime.companion import Companion
from fcstack.runtime.loop import run
from fcstack.sim.run import run_scenario
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from sitl.board import BoardCore

DURATION_S = 2.0


def fly_lockstep_over_udp(scenario_name: str, duration_s: float):
    vehicle, gains, scenario = load_vehicle(), load_gains(), load_scenario(scenario_name)
    board_link = open_link("udpin:127.0.0.1:0")
    port = board_link.local_address[1]
    board = BoardCore(vehicle, scenario, True, time.monotonic(), duration_s, tap=AppliedCommands())
    th = threading.Thread(target=run, args=(board_link, board), daemon=True)
    th.start()
    ctrl = TlcController(vehicle, gains, scenario.control_hz, scenario.mode)
    comp = Companion(ctrl, make_reference(scenario.trajectory), duration_s, time.monotonic(),
                     vehicle.omega_max_rad_s)
    with open_link(f"udpout:127.0.0.1:{port}") as link:
        run(link, comp)
    th.join(10)
    board_link.close()
    return board, comp


def test_udp_lockstep_matches_in_process_bit_for_bit():
    board, comp = fly_lockstep_over_udp("case-b", DURATION_S)
    assert comp.exit_code == 0, comp.reason
    assert not board.failed, board.reason
    ref = run_scenario(load_vehicle(), load_gains(), load_scenario("case-b"), duration_s=DURATION_S)
    n = round(DURATION_S * 250) + 1
    assert len(board.tap.commands) == n
    assert board.tap.commands == ref.commands[:n]


def test_two_lockstep_runs_are_identical():
    a, _ = fly_lockstep_over_udp("case-b", 1.0)
    b, _ = fly_lockstep_over_udp("case-b", 1.0)
    assert a.tap.commands == b.tap.commands and len(a.tap.commands) == 251
    assert a.world.state == b.world.state
