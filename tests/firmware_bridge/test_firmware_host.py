"""The host build of the board firmware against the Python board (BoardCore), from one input.

The companion stack (``Companion`` with the TLC controller) flies each board on a simulated clock,
1 ms per step; every byte either board sends goes to its own companion, and both get the same
injected bad commands. The two boards must send the same messages (the firmware adds its DEBUG_VECT
timing reports), count the same rejections, and fly the plant along the same path.
"""

from __future__ import annotations

import math
import time

import pytest
from fw_sim import PyBoard, TruthTrack, fly_in_process, messages
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_scenario, load_vehicle
from fcstack.core import wire as c
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.link.signing import MavlinkSigning
from fcstack.runtime.companion import Companion
from firmware_bridge.firmware_build import build_firmware
from firmware_bridge.fw_host import HostBoard, HostFirmware
from firmware_bridge.plant_link import PlantSide
from sitl.board import BoardCore

# BoardCore's names for the firmware's counters.
REJECTS = {"bad_active_mask": "reject_mask", "bad_time": "reject_time", "non_finite": "reject_nonfinite",
           "negative": "reject_negative", "above_max": "reject_above_max"}


@pytest.fixture(scope="module")
def fw_host(tmp_path_factory):
    return build_firmware("host", tmp_path_factory.mktemp("fw_host")).binary


def bad_commands(t_arm_ms: int):
    """Injected frames from the companion's identity (and one from a stranger), by time: bad motor commands,
    and disarms that must not be obeyed (misaddressed, MAVLink 1, signed on a link without a key)."""
    mav = MavlinkCodec(*COMPANION)
    stranger = MavlinkCodec(2, 191)
    signed = MavlinkCodec(*COMPANION, signing=MavlinkSigning(bytes(32), clock_s=time.time))
    v1 = mavlink1.MAVLink(None, *COMPANION)
    far = 10**6

    def command_long(target, command, param1):
        return mav.encode(mavlink.MAVLink_command_long_message(*target, command, 0, param1, 0, 0, 0, 0, 0, 0))

    def aos(time_usec, omega, active=0b1111):
        payload = mavlink.MAVLink_actuator_output_status_message(time_usec, active, list(omega) + [0.0] * 28)
        return mav.encode(payload)

    plan = {
        0: aos(0, [400.0] * 4),  # before the arm (it comes at 2 ms): ignored, counted
        t_arm_ms + 40: aos(4000, [400.0, math.nan, 400.0, 400.0]),
        t_arm_ms + 44: aos(4000, [400.0, 400.0, math.inf, 400.0]),
        t_arm_ms + 48: aos(4000, [400.0, 400.0, 400.0, -1e-3]),
        t_arm_ms + 52: aos(4000, [400.0, 1000.001, 400.0, 400.0]),
        t_arm_ms + 56: aos(4000, [400.0] * 4, active=0b0111),
        t_arm_ms + 60: aos(4500, [400.0] * 4),  # not a whole millisecond
        t_arm_ms + 64: aos(far * 1000, [400.0] * 4),  # answers a sample never sent
        t_arm_ms + 68: stranger.actuator_output_status(0, (400.0,) * 4),
        t_arm_ms + 72: command_long((1, 2), c.MAV_CMD_COMPONENT_ARM_DISARM, 0.0),  # another component's
        t_arm_ms + 76: command_long((1, 0), c.MAV_CMD_COMPONENT_ARM_DISARM, 0.0),  # broadcast: not ours either
        t_arm_ms + 80: command_long(BOARD, c.MAV_CMD_COMPONENT_ARM_DISARM, math.nan),  # denied
        t_arm_ms + 84: v1.command_long_encode(*BOARD, c.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0).pack(v1),
        t_arm_ms + 88: signed.command_long_arm(False, *BOARD),
    }
    return lambda t_ms: plan.get(t_ms, b"")


def assert_same_messages(py: dict, fw: dict) -> None:
    """Equal, but for one sample at the very end: when the last answer and the disarm arrive together,
    BoardCore steps its plant and sends the next sample before it reads the disarm; the firmware's
    plant is on another UART, and its next sample arrives after the disarm (dropped, counted)."""
    assert {k for k in fw if k != "DEBUG_VECT"} == set(py)
    for kind, extra in (("ATTITUDE_QUATERNION", 1), ("LOCAL_POSITION_NED", 1), ("RAW_RPM", 4)):
        if kind in py and len(py[kind]) > len(fw[kind]):
            assert len(py[kind]) - len(fw[kind]) <= extra, kind
            py = {**py, kind: py[kind][:len(fw[kind])]}
    for kind, msgs in py.items():
        if kind == "RAW_RPM":  # rpm = omega * 30 / pi: float64 then float32 in Python, float32 in C
            assert [m["index"] for m in fw[kind]] == [m["index"] for m in msgs]
            for a, b in zip(msgs, fw[kind]):
                assert b["frequency"] == pytest.approx(a["frequency"], rel=1e-6, abs=1e-3)
        else:
            assert fw[kind] == msgs, kind


def boards(fw_host, scenario_name: str, lockstep: bool):
    vehicle, scenario = load_vehicle(), load_scenario(scenario_name)
    py = PyBoard(BoardCore(vehicle, scenario, lockstep, 0.0, tap=TruthTrack()))
    fw = HostFirmware(fw_host)
    return vehicle, scenario, py, fw, HostBoard(fw, PlantSide(vehicle, scenario, lockstep, 0.0, tap=TruthTrack()))


def _arm_ms(comp: Companion) -> int:
    return next(round(e["t_wall_s"] * 1000) for e in comp.stats.events if e["kind"] == "arm")


@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "real-time"])
def test_the_firmware_flies_case_b_as_the_python_board_does(fw_host, lockstep):
    vehicle, scenario, py, fw, host = boards(fw_host, "case-b", lockstep)
    with fw:
        # Where the arm falls is known from a dry run of the Python board; the injections follow it.
        _, probe = fly_in_process(PyBoard(BoardCore(vehicle, scenario, lockstep, 0.0)), lockstep, 0.3, scenario, vehicle)
        inject = bad_commands(_arm_ms(probe))
        py_msgs, py_comp = fly_in_process(py, lockstep, 2.0, scenario, vehicle, inject, drop_at_ms=(400,))
        fw_msgs, fw_comp = fly_in_process(host, lockstep, 2.0, scenario, vehicle, bad_commands(_arm_ms(probe)),
                               drop_at_ms=(400,))
    assert py_comp.exit_code == fw_comp.exit_code == 0, (py_comp.reason, fw_comp.reason)
    assert_same_messages(py_msgs, fw_msgs)
    assert len(py_msgs["ATTITUDE_QUATERNION"]) > 500
    assert [e["base_mode"] for e in fw_msgs["HEARTBEAT"]][-1] == 0  # disarmed at the end
    assert {e["custom_mode"] for e in fw_msgs["HEARTBEAT"]} == {1 if lockstep else 0}
    # The same path, exactly: the plants got the same speeds at the same ticks.
    assert host.plant.tap.states == py.core.tap.states
    assert len(py.core.tap.states) > 400
    st, k = py.core.stats, host.plant.status
    assert k["commands_applied"] == st.commands_applied > 400
    for py_name, fw_name in REJECTS.items():
        assert k[fw_name] == st.commands_rejected.get(py_name, 0) == (2 if py_name == "non_finite" else 1), fw_name
    assert k["commands_stale"] == st.commands_stale >= 1
    assert k["commands_while_disarmed"] == st.commands_disarmed == 1
    link = py.core.codec.counters
    assert k["wrong_source"] == link.wrong_source == 1
    # The disarms that must not be obeyed were not (the flight went on to its end), and were counted alike.
    assert k["misaddressed"] == st.commands_misaddressed == 2
    assert k["arm_refused"] == st.commands_bad_param == 1
    assert k["mavlink1_rejected"] == link.mavlink1_rejected == 1
    assert k["signed_unexpected"] == link.signed_unexpected == 1
    assert k["companions"] == st.companions == 1
    assert st.samples_sent - k["samples_sent"] in (0, 1) and k["resends"] == st.resends  # see assert_same_messages
    if lockstep:
        assert st.resends >= 1  # the dropped answer at 400 ms
    assert k["parse_errors"] == 0 and k["armed"] == 0 and k["last_why"] == 2  # disarmed by the companion
    # Timing reports, in the firmware's clock (ns on the host build).
    debug = {d["name"] for d in fw_msgs["DEBUG_VECT"]}
    assert debug == {"rx_cyc", "cmd_cyc"}
    assert k["frame_cycles_n"] > 400 and k["cmd_cycles_n"] == k["commands_applied"]


def test_the_firmware_watchdog_fires_as_the_python_board_does(fw_host):
    vehicle, scenario, py, fw, host = boards(fw_host, "hover", False)
    with fw:
        py_msgs, py_comp = fly_in_process(py, False, 5.0, scenario, vehicle, mute_from_ms=1000)
        fw_msgs, fw_comp = fly_in_process(host, False, 5.0, scenario, vehicle, mute_from_ms=1000)
    assert_same_messages(py_msgs, fw_msgs)
    assert fw_msgs["STATUSTEXT"][0]["text"].startswith("command watchdog")
    k = host.plant.status
    assert k["watchdogs"] == 1 and k["last_why"] == 3 and k["armed"] == 0
    # The last command reached the board at 999 ms or 1000 ms; 200 ms on, the motors stop.
    assert k["watchdog_after_ms"] == c.COMMAND_WATCHDOG_MS and k["watchdog_poll_gap_ms"] == 1
    stop = [m for _, m in host.plant.motor_log if not m.armed]
    assert stop and stop[0].why == "watchdog" and stop[0].omega_rad_s == (0.0,) * 4
    assert host.plant.failed and "watchdog" in host.plant.reason
    assert py.core.failed and "watchdog" in py.core.reason


def test_lockstep_without_answers_stops_after_two_seconds(fw_host):
    vehicle, scenario, py, fw, host = boards(fw_host, "hover", True)
    with fw:
        fw_msgs, _ = fly_in_process(host, True, 5.0, scenario, vehicle, mute_from_ms=500)
    k = host.plant.status
    assert k["no_progress"] == 1 and k["last_why"] == 4 and k["watchdogs"] == 0
    assert 15 <= k["resends"] <= 21  # every 100 ms for 2 s
    assert fw_msgs["STATUSTEXT"][-1]["text"].startswith("lockstep: no valid answer")


def test_bad_arm_commands_are_refused(fw_host):
    vehicle, scenario, _, fw, host = boards(fw_host, "hover", False)
    mav = MavlinkCodec(*COMPANION)
    half = mav.encode(mavlink.MAVLink_command_long_message(*BOARD, c.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.5,
                                                           0, 0, 0, 0, 0, 0))
    other = mav.encode(mavlink.MAVLink_command_long_message(*BOARD, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 0, 0, 0,
                                                            0, 0, 0))
    with fw:
        out = host.step(0, 0.0) + host.step(1, 0.001, half + other) + host.step(1001, 1.001)
    acks = messages(out)["COMMAND_ACK"]
    assert [(a["command"], a["result"]) for a in acks] == [
        (c.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_DENIED),
        (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_UNSUPPORTED)]
    assert host.plant.status["arm_refused"] == 1 and host.plant.status["armed"] == 0


def test_a_signed_flight_and_an_unsigned_disarm_refused(fw_host):
    key = bytes(range(32))
    vehicle, scenario = load_vehicle(), load_scenario("hover")
    plant = PlantSide(vehicle, scenario, True, 0.0, signing_key=key, unix_time_s=time.time())
    stranger = MavlinkCodec(*COMPANION)  # the companion's identity, without the key
    forged = {100: stranger.command_long_arm(False, *BOARD)}
    with HostFirmware(fw_host) as fw:
        host = HostBoard(fw, plant)
        msgs, comp = fly_in_process(host, True, 1.0, scenario, vehicle, inject=lambda t: forged.get(t, b""),
                                    codec=MavlinkCodec(*COMPANION, signing=MavlinkSigning(key, clock_s=time.time), peer=BOARD))
    # The companion verified every frame of the board (it flew), the board refused the unsigned disarm.
    assert comp.exit_code == 0, comp.reason
    assert comp.stats.samples == 251 and comp.codec.counters.signature_failures == 0
    assert comp.codec.counters.unsigned_rejected == 0
    k = plant.status
    assert k["commands_applied"] == 251 and k["last_why"] == 2 and k["parse_errors"] >= 1
    assert plant.world.t_s >= 1.0  # the forged disarm (about t = 0.1 s) did not end the flight
    assert len(msgs["ATTITUDE_QUATERNION"]) >= 251


def test_a_quiet_companion_is_let_go_while_disarmed(fw_host):
    """Disarmed, both boards answer a companion's first heartbeat at once, and after 3 s without a frame
    from it they take the next heartbeat as a new companion's (answered at once again)."""
    _, _, py, fw, host = boards(fw_host, "hover", False)
    hb = MavlinkCodec(*COMPANION).heartbeat(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID)
    plan = {10: hb, 2010: hb, 5500: hb}  # 2010: 2 s after the first (the same companion); 5500: 3.49 s after
    answered = {}
    with fw:
        for board in (py, host):
            for t_ms in range(0, 6100):  # the firmware reports its counters once a second
                out = board.step(t_ms, t_ms / 1000.0, plan.get(t_ms, b""))
                if t_ms in plan:
                    answered[(board is host, t_ms)] = len(messages(out).get("HEARTBEAT", []))
    assert answered == {(fw, t): n for fw in (False, True) for t, n in ((10, 1), (2010, 0), (5500, 1))}
    assert host.plant.status["companions"] == py.core.stats.companions == 2
