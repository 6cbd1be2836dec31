"""Ground stations against real ``fcstack sitl`` + ``fcstack fly`` processes, with pymavlink as a plain GCS.

A udpin endpoint serves two clients at once; a signed link answers only signed frames and counts the
unsigned and forged ones; bad input while disarmed is answered, never ignored, and changes nothing.
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink
from runtime_procs import Procs, free_udp_port

from fcstack.app.fly import FlyOptions, run_fly
from fcstack.core.errors import InputError

pytestmark = pytest.mark.process

os.environ.setdefault("MAVLINK20", "1")


def gcs(conn: str, sysid: int = 255, compid: int = 190):
    m = mavutil.mavlink_connection(conn, source_system=sysid, source_component=compid, dialect="common")
    m.WIRE_PROTOCOL_VERSION = "2.0"
    m.mav.WIRE_PROTOCOL_VERSION = "2.0"
    return m


def collect(m, until, timeout_s: float = 30.0, poke=None) -> list:
    """Messages from ``m`` until ``until(msgs)`` holds; ``poke()`` is called every half second meanwhile."""
    got: list = []
    deadline = time.monotonic() + timeout_s
    next_poke = 0.0
    while time.monotonic() < deadline:
        if poke is not None and time.monotonic() >= next_poke:
            poke()
            next_poke = time.monotonic() + 0.5
        msg = m.recv_match(blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() != "BAD_DATA":
            got.append(msg)
            if until(got):
                return got
    raise AssertionError(f"not within {timeout_s:g} s; got {sorted({g.get_type() for g in got})}")


def of(msgs, kind: str) -> list:
    return [x for x in msgs if x.get_type() == kind]


def request_version(m):
    m.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                            0, 0, 0, 0, 0, 0)


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "gcs.key"
    path.write_bytes(os.urandom(32))
    return path


def test_udpin_serves_two_signed_ground_stations_and_drops_unsigned_and_forged_frames(tmp_path, key_file):
    port = free_udp_port()
    key = key_file.read_bytes()
    with Procs() as ps:
        _, board = ps.sitl(tmp_path, "--scenario", "hover", "--duration", "6")
        fly = ps.fly(board, "--trajectory", "hover", "--duration", "4", "--gcs", f"udpin:127.0.0.1:{port}",
                     "--gcs-signing-key", str(key_file))
        fly.wait_line("ground station link udpin", 60)
        a, b = gcs(f"udpout:127.0.0.1:{port}"), gcs(f"udpout:127.0.0.1:{port}", 245, 190)
        forger, plain = gcs(f"udpout:127.0.0.1:{free_udp_port()}"), gcs(f"udpout:127.0.0.1:{free_udp_port()}")
        for m in (a, b):
            m.setup_signing(key, sign_outgoing=True)
        forger.setup_signing(os.urandom(32), sign_outgoing=True)
        try:
            def hello(m):
                return lambda: m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

            got_a = collect(a, lambda ms: of(ms, "HEARTBEAT") and of(ms, "ATTITUDE"), poke=hello(a))
            got_b = collect(b, lambda ms: of(ms, "HEARTBEAT") and of(ms, "ATTITUDE"), poke=hello(b))
            # From a's address (a client the vehicle serves): an unsigned and a forged request get nothing.
            for enc in (plain, forger):
                frame = enc.mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
                a.write(frame.pack(enc.mav))
            early = collect(a, lambda ms: len(ms) > 30)
            # b asks, signed; the answer reaches b (and, relayed to every client as mavlink-router does, a).
            answers = collect(b, lambda ms: of(ms, "AUTOPILOT_VERSION"), poke=lambda: request_version(b))
        finally:
            for m in (a, b, forger, plain):
                m.close()
        rc, s = fly.finish(30)
    assert rc == 0 and s["ok"], s["reason"]
    for got in (got_a, got_b):
        hb = of(got, "HEARTBEAT")[0]
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC)
        assert all(x.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED for x in got)
    assert not of(early, "AUTOPILOT_VERSION")
    acks = [x for x in of(answers, "COMMAND_ACK") if x.command == mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert acks and acks[0].result == mavlink.MAV_RESULT_ACCEPTED and acks[0].target_system == 245
    version = of(answers, "AUTOPILOT_VERSION")[0]
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    link = s["gcs"][f"udpin:127.0.0.1:{port}"]
    assert link["clients_seen"] == 2 and set(link["senders"]) == {"255/190", "245/190"}
    assert link["gcs_heartbeats"] >= 2
    assert link["unsigned_rejected"] >= 1 and link["signature_failures"] >= 1


@pytest.mark.parametrize("opts, message", [
    (FlyOptions(gcs=("udpout:127.0.0.1:99999",)), "--gcs udpout:127.0.0.1:99999: port 99999 out of range"),
    (FlyOptions(gcs=("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14550")), "given twice"),
    (FlyOptions(origin="47.3,8.5"), "--origin '47.3,8.5': expected LAT,LON,ALT"),
    (FlyOptions(origin="95,8.5,400"), "latitude 95 must be within"),
    (FlyOptions(gcs_signing_key="/nonexistent/key"), "/nonexistent/key"),
])
def test_bad_ground_station_options_are_one_line_errors(opts, message):
    with pytest.raises(InputError) as e:
        run_fly(opts)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_bad_input_from_a_plain_ground_station_is_answered_and_changes_nothing(tmp_path):
    """Operator mode on the ground scenario, pymavlink as the ground station: a takeoff while disarmed, a
    parameter set to NaN and to an unknown name, a mission item with an unsupported command. Each gets its
    answer (COMMAND_ACK DENIED, PARAM_VALUE with the unchanged value, MISSION_ACK with the error) and a
    STATUSTEXT saying why; nothing changes and the vehicle stays disarmed and ready."""
    port = free_udp_port()
    m = gcs(f"udpin:127.0.0.1:{port}")
    try:
        with Procs() as ps:
            _, board = ps.sitl(tmp_path, "--scenario", "ground", "--lockstep")
            fly = ps.start("fly", "--connect", f"udpout:127.0.0.1:{board}", "--gcs", f"udpout:127.0.0.1:{port}",
                           "--no-log", "--json", "--quiet")
            collect(m, lambda ms: of(ms, "HEARTBEAT"), timeout_s=60)

            def texts(ms):
                return " | ".join(x.text for x in of(ms, "STATUSTEXT"))

            m.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, float("nan"), 0, 0, 5.0)
            got = collect(m, lambda ms: [a for a in of(ms, "COMMAND_ACK") if a.command == mavlink.MAV_CMD_NAV_TAKEOFF]
                          and "takeoff" in texts(ms).lower())
            ack = [a for a in of(got, "COMMAND_ACK") if a.command == mavlink.MAV_CMD_NAV_TAKEOFF][0]
            assert ack.result == mavlink.MAV_RESULT_DENIED and "takeoff" in texts(got).lower()

            m.mav.param_request_read_send(1, 1, b"POS_O_WN_X", -1)
            before = collect(m, lambda ms: of(ms, "PARAM_VALUE"))[-1].param_value
            m.mav.param_set_send(1, 1, b"POS_O_WN_X", float("nan"), mavlink.MAV_PARAM_TYPE_REAL32)
            got = collect(m, lambda ms: of(ms, "PARAM_VALUE") and "POS_O_WN_X" in texts(ms))
            assert of(got, "PARAM_VALUE")[0].param_id == "POS_O_WN_X" and of(got, "PARAM_VALUE")[0].param_value == before
            m.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
            got = collect(m, lambda ms: "NO_SUCH_PARAM" in texts(ms))

            m.mav.mission_count_send(1, 1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
            collect(m, lambda ms: of(ms, "MISSION_REQUEST_INT") or of(ms, "MISSION_REQUEST"))
            m.mav.mission_item_int_send(1, 1, 0, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_CMD_DO_SET_SERVO, 1, 1,
                                        0, 0, 0, 0, 0, 0, 0, mavlink.MAV_MISSION_TYPE_MISSION)
            got = collect(m, lambda ms: of(ms, "MISSION_ACK"))
            assert of(got, "MISSION_ACK")[0].type == mavlink.MAV_MISSION_UNSUPPORTED

            hb = collect(m, lambda ms: of(ms, "HEARTBEAT"))
            assert not of(hb, "HEARTBEAT")[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            fly.signal(signal.SIGTERM)
            rc, s = fly.finish(30)
    finally:
        m.close()
    assert rc == 130 and s["vehicle"]["mode"] == "disarmed" and s["vehicle"]["flights"] == 0
    refused = s["vehicle"]["refused"]
    assert refused.get("command_denied", 0) >= 1 and sum(refused.values()) >= 4, refused


def test_hostile_values_from_a_ground_station_in_flight_are_refused_and_the_flight_goes_on(tmp_path):
    """A scripted real-time hover with a plain ground station attached: once airborne it sends DO_SET_MODE
    with a NaN mode, SET_MESSAGE_INTERVAL with an infinite message id and an offboard setpoint 11 km down.
    Each of these once raised inside the loop, which then stopped commanding; now the two commands are
    answered DENIED, the setpoint is ignored with a STATUSTEXT, and the flight runs its whole duration."""
    port = free_udp_port()
    m = gcs(f"udpin:127.0.0.1:{port}")
    try:
        with Procs() as ps:
            _, board = ps.sitl(tmp_path, "--scenario", "hover", "--duration", "60")
            fly = ps.start("fly", "--connect", f"udpout:127.0.0.1:{board}", "--duration", "6",
                           "--gcs", f"udpout:127.0.0.1:{port}", "--no-log", "--json", "--quiet")
            collect(m, lambda ms: [h for h in of(ms, "HEARTBEAT") if h.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED],
                    timeout_s=60)
            m.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, float("nan"), 0, 0, 0, 0, 0, 0)
            m.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, float("inf"), 1e5, 0, 0, 0, 0, 0)
            m.mav.set_position_target_local_ned_send(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000111111111000,
                                                     0, 0, 11396.0, 0, 0, 0, 0, 0, 0, 0, 0)
            got = collect(m, lambda ms: len(of(ms, "COMMAND_ACK")) >= 2
                          and "navigation limit" in "".join(x.text for x in of(ms, "STATUSTEXT")))
            rc, s = fly.finish(60)
    finally:
        m.close()
    acks = {a.command: a.result for a in of(got, "COMMAND_ACK")}
    assert acks == {mavlink.MAV_CMD_DO_SET_MODE: mavlink.MAV_RESULT_DENIED,
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: mavlink.MAV_RESULT_DENIED}
    assert rc == 0 and s["reason"] == "flight of 6 s complete", (rc, s.get("reason"))
    assert next(iter(s["gcs"].values()))["handler_errors"] == 0
