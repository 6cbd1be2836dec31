"""Hostile input: no single forged or corrupted frame takes over or ends a flight (issue reproducers).

In-process machines on the fake clock (``Rig``) for the frame-level cases; real UDP sockets with a third,
forging socket for the peer-binding cases, compared bit for bit with the same flight unattacked.
"""

from __future__ import annotations

import math
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink
from runtime_rig import Rig

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.taps import AppliedCommands
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.link.signing import MavlinkSigning
from fcstack.runtime.companion import FINAL_CONFIRM_S, Companion
from fcstack.runtime.loop import run
from fcstack.sim.run import run_scenario
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from sitl.board import BoardCore

KEY = bytes(range(32))
WRONG_KEY = bytes(range(1, 33))
SAMPLES_1S = 251
PERIOD_S = 0.004


def cut_signed_frame(codec: MavlinkCodec) -> bytes:
    """A CRC-valid frame with the signed flag whose 13-byte signature block is missing."""
    frame = bytearray(codec.heartbeat(2, 3))
    return bytes(frame[: len(frame) - 13])


@pytest.mark.parametrize("joined", [False, True], ids=["own-datagram", "same-datagram"])
def test_frames_with_a_cut_signature_never_eat_the_genuine_sample(joined):
    def hook(d, rig):
        cut = cut_signed_frame(rig.forge)
        return [cut + d] if joined else [cut, d]

    rig = Rig(lockstep=True, key=KEY, to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S and s["link"]["frames_received"] > 2 * SAMPLES_1S


def test_the_13_zero_bytes_reproducer_costs_no_genuine_sample():
    poison = bytes(13) + bytes.fromhex("fd0901000002010000000000000002000004031fea")
    rig = Rig(to_companion=lambda d, rig: [poison, d]).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    assert rig.comp.summary()["samples"] == SAMPLES_1S


@pytest.mark.parametrize("lockstep", [False, True], ids=["real-time", "lockstep"])
def test_a_sample_slightly_ahead_is_refused_and_the_flight_goes_on(lockstep):
    forged = []

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or not rig.board.armed or (stamp // 4) % 25:
            return [d]
        forged.append(stamp + 26)
        return [d, rig.sample(stamp + 26, pos=(3.0, 0.0, 0.0))]

    rig = Rig(lockstep=lockstep, to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S and s["nav_rejected"]["future"] >= 2 * (len(forged) - 1)
    assert not {n.time_boot_ms for n in rig.controller.navs} & set(forged)


@pytest.mark.parametrize(("field", "value"), [("omega", (1e6, 0.0, 0.0)), ("pos", (1e30, 0.0, 0.0)),
                                              ("vel", (0.0, 0.0, -1e30))])
def test_huge_finite_values_are_never_flown(field, value):
    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or not rig.board.armed:
            return [d]
        return [rig.sample(stamp, **{field: value}), d]  # the forgery first, then the genuine sample

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["nav_rejected"]["implausible"] > 200
    assert all(max(map(abs, n.omega_body_rad_s)) < 1.0 and max(map(abs, n.pos_ned_m)) < 1.0
               for n in rig.controller.navs)


def test_the_board_ignores_misaddressed_non_finite_and_mavlink1_disarms():
    stranger_target = MavlinkCodec(*COMPANION).command_long_arm(False, 42, 99)
    nan_param = bytearray(MavlinkCodec(*COMPANION).command_long_arm(False, *BOARD))
    mav = mavlink.MAVLink(None, *COMPANION)
    v1 = mav.command_long_encode(BOARD[0], BOARD[1], mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                 0.0, 0, 0, 0, 0, 0, 0).pack(mav, force_mavlink1=True)
    nan_codec = MavlinkCodec(*COMPANION)
    nan_frame = nan_codec._frame(mavlink.MAVLINK_MSG_ID_COMMAND_LONG, bytes((152,)), bytes(
        mavlink.MAVLink_command_long_message(BOARD[0], BOARD[1], 400, 0, math.nan, 0, 0, 0, 0, 0, 0).pack(
            mavlink.MAVLink(None, *COMPANION))[10:-2]))
    del nan_param
    sent = []

    def hook(d, rig):
        if rig.board.armed and len(rig.commands) in (50, 51, 52) and len(sent) < 3:
            sent.append(len(rig.commands))
            return [d, (stranger_target, nan_frame, v1)[len(sent) - 1]]
        return [d]

    rig = Rig(to_board=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    b = rig.board.summary()
    assert b["commands_misaddressed"] == 1 and b["commands_bad_param"] == 1
    assert b["link"]["mavlink1_rejected"] == 1
    assert rig.board.summary()["reason"].startswith("disarmed by the companion at t = 1.0")


def test_a_statustext_flood_is_kept_in_bounded_records():
    flood = MavlinkCodec(*BOARD)

    def hook(d, rig):
        return [d, *(flood.statustext(f"flood {i} " + "x" * 40, 6) for i in range(4))]

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["statustext_received"] > 1000
    assert len(rig.comp.stats.statustext) == 20 and len(s["events"]) == 200 and s["events_dropped"] > 800


def test_fly_ends_one_watchdog_period_after_its_disarm_when_the_board_is_gone():
    rig = Rig(duration_s=5.0, to_companion=lambda d, rig: [d] if rig.t < 0.5 else [])
    rig.run(until_s=3.0)
    assert rig.comp.done and not rig.comp.summary()["ok"]
    disarm_at = rig.disarm_sent_s
    done_at = next(e["t_wall_s"] for e in rig.comp.summary()["events"] if "no confirmation" in e["text"])
    assert disarm_at is not None and done_at - disarm_at <= 0.1 + PERIOD_S



@pytest.mark.parametrize("lockstep, n_lost", [(False, 2), (True, 6)], ids=["real-time", "lockstep"])
def test_lost_disarm_copies_are_sent_again_while_the_board_is_heard(lockstep, n_lost):
    """A noisy line loses the end-of-flight disarm and its first copies: the companion keeps sending it while
    the board is still heard, and the board ends disarmed by the companion, not by its own watchdog (in real
    time its 200 ms command watchdog comes first after four lost copies; in lockstep it waits 2 s)."""
    lost = []

    def hook(d, rig):
        if rig.disarm_sent_s is not None and len(lost) < n_lost and any(
                m.id == mavlink.MAVLINK_MSG_ID_COMMAND_LONG for m in rig.messages(d)):
            lost.append(rig.t)
            return []
        return [d]

    rig = Rig(lockstep=lockstep, duration_s=1.0, to_board=hook).run(until_s=5.0)
    s, b = rig.comp.summary(), rig.board.summary()
    assert len(lost) == n_lost and lost[-1] - lost[0] >= (n_lost - 1) * 0.05 - 1e-9  # every half watchdog period
    assert s["ok"] and "complete" in s["reason"], s["reason"]
    assert [e for e in s["events"] if e["text"] == "disarmed"], s["events"]
    assert b["reason"].startswith("disarmed by the companion"), b["reason"]


def _drop_last_command(times: int):
    """A ``to_board`` hook that loses the flight's last motor command (stamp t0 + duration) ``times`` times."""
    lost = []

    def hook(d, rig):
        t0 = rig.comp.t0_ms
        if t0 is not None and len(lost) < times and any(
                m.id == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS and m.time_usec // 1000 - t0 == 1000
                for m in rig.messages(d)):
            lost.append(rig.t)
            return []
        return [d]
    return hook, lost


def test_a_lost_last_command_is_sent_again_before_the_lockstep_disarm():
    """Lockstep: the disarm right behind the last command would overtake it when that command is lost, and
    the board would end one period short. The companion disarms once the board's next sample shows the
    command applied, and answers the board's re-send of the last sample meanwhile."""
    hook, lost = _drop_last_command(1)
    rig = Rig(lockstep=True, duration_s=1.0, to_board=hook).run(until_s=5.0)
    s, b = rig.comp.summary(), rig.board.summary()
    assert len(lost) == 1 and s["ok"] and "complete" in s["reason"], s["reason"]
    assert s["samples"] == 251 and b["commands_applied"] == 251  # t = 0 to 1 s inclusive, every one applied
    assert s["repeats_answered"] >= 1
    assert rig.disarm_sent_s - lost[0] >= 0.1  # after the board's 0.1 s re-send was answered
    assert b["reason"].startswith("disarmed by the companion"), b["reason"]


def test_the_lockstep_disarm_goes_anyway_when_the_last_command_never_shows_as_applied():
    hook, lost = _drop_last_command(1000)
    rig = Rig(lockstep=True, duration_s=1.0, to_board=hook).run(until_s=5.0)
    s, b = rig.comp.summary(), rig.board.summary()
    assert s["ok"] and "complete" in s["reason"], s["reason"]
    assert b["commands_applied"] == 250 and len(lost) >= 3  # the re-sends were answered, and lost too
    assert FINAL_CONFIRM_S - 1e-9 <= rig.disarm_sent_s - lost[0] <= FINAL_CONFIRM_S + 2 * PERIOD_S
    assert b["reason"].startswith("disarmed by the companion"), b["reason"]


# --- a third socket on the loopback -----------------------------------------------------------------------


def fly_lockstep(duration_s: float, key: bytes | None, attack: bool):
    """Board and companion over real UDP in lockstep; with ``attack``, a third socket forges heartbeats,
    navigation samples, disarms and junk at both ends. Before the companion is up it sends junk only, and
    on a signed link also wrongly signed heartbeats: on an unsigned link a forger that completes the
    handshake first is the companion, which only signing can prevent."""
    vehicle, gains, scenario = load_vehicle(), load_gains(), load_scenario("case-b")

    def signing(k):
        return None if k is None else MavlinkSigning(k, clock_s=time.time)

    board_link = open_link("udpin:127.0.0.1:0")
    port = board_link.local_address[1]
    board = BoardCore(vehicle, scenario, True, time.monotonic(), duration_s, tap=AppliedCommands(),
                      codec=MavlinkCodec(*BOARD, signing=signing(key), peer=COMPANION, datagrams=True))
    link = open_link(f"udpout:127.0.0.1:{port}")
    comp_port = link.local_address[1]
    stop, companion_up = threading.Event(), threading.Event()
    forged = [0]

    def attacker():
        forge_b = MavlinkCodec(*BOARD, signing=signing(WRONG_KEY) if key else None)
        forge_c = MavlinkCodec(*COMPANION, signing=signing(WRONG_KEY) if key else None)
        unsigned_b, unsigned_c = MavlinkCodec(*BOARD), MavlinkCodec(*COMPANION)
        with open_link(f"udpout:127.0.0.1:{port}") as to_board, open_link(f"udpout:127.0.0.1:{comp_port}") as to_comp:
            k = 0
            last_period = None
            while not stop.is_set():
                if companion_up.is_set():
                    # One round per board period: the attack keeps pace with the flight however fast the
                    # lockstep runs, instead of a fixed number per wall second.
                    period = board.pending_ms
                    if period == last_period:
                        time.sleep(0.0001)
                        continue
                    last_period = period
                k += 1
                stamp = 4 * k
                to_board.send(bytes(13) + bytes.fromhex("fd0901000002010000000000000002000004031fea"))
                if key is not None:
                    to_board.send(forge_c.heartbeat(18, 8))
                if not companion_up.is_set():
                    time.sleep(0.002)
                    continue
                for codec in (forge_b, unsigned_b):
                    to_comp.send(codec.heartbeat(2, 0, 0, 0))  # "disarmed"
                    to_comp.send(codec.attitude_quaternion(stamp, (0.0, 1.0, 0.0, 0.0), (3.0, 0.0, 0.0))
                                 + codec.local_position_ned(stamp, (50.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
                for codec in (forge_c, unsigned_c):
                    to_board.send(codec.heartbeat(18, 8))
                    to_board.send(codec.command_long_arm(False, *BOARD))
                    to_board.send(codec.actuator_output_status(stamp, (900.0, 0.0, 900.0, 0.0)))
                forged[0] += 1

    th_attack = threading.Thread(target=attacker, daemon=True)
    if attack:
        th_attack.start()
        time.sleep(0.1)  # the board hears the forger first
    th = threading.Thread(target=run, args=(board_link, board), daemon=True)
    th.start()
    ctrl = TlcController(vehicle, gains, scenario.control_hz, scenario.mode)
    comp = Companion(ctrl, make_reference(scenario.trajectory), duration_s, time.monotonic(),
                     vehicle.omega_max_rad_s, MavlinkCodec(*COMPANION, signing=signing(key), peer=BOARD,
                                                           datagrams=True))
    th_comp = threading.Thread(target=run, args=(link, comp), daemon=True)
    try:
        th_comp.start()
        t0 = time.monotonic()
        while not board.companion_seen and time.monotonic() - t0 < 10.0:
            time.sleep(0.001)
        companion_up.set()
        th_comp.join(60)
        th.join(20)
        assert comp.done and board.done, "the flight did not end"
    finally:
        stop.set()
        if attack:
            th_attack.join(5)
        link.close()
        board_link.close()
    return board, comp, board_link, link, forged[0]


@pytest.mark.process
@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signed"])
def test_a_forging_third_socket_changes_nothing_bit_for_bit(key):
    duration_s = 2.0
    board, comp, board_link, link, forged = fly_lockstep(duration_s, key, attack=True)
    assert comp.exit_code == 0, comp.reason
    assert not board.failed, board.reason
    ref = run_scenario(load_vehicle(), load_gains(), load_scenario("case-b"), duration_s=duration_s)
    n = round(duration_s * 250) + 1
    assert forged > 50
    assert board.tap.commands == ref.commands[:n]  # identical, bit for bit, to the flight without the attack
    assert link.dropped_foreign > 0 and board_link.dropped_foreign > 0
    assert board.stats.companions == 1
