"""The ground-station link protocol: what a GCS message gets back, what telemetry says, from a status snapshot."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.types import NavSample, Reference
from fcstack.link.codec import MavlinkCodec
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.groundlink import (
    DEFAULT_RATES_HZ,
    MAX_RATE_HZ,
    PREARM,
    GroundLink,
    euler_from_quat,
    version_number,
)

M = mavlink
ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
HALF_YAW = (math.cos(0.3), 0.0, 0.0, math.sin(0.3))  # yaw 0.6 rad


@dataclass(frozen=True)
class Status:  # the VehicleStatus fields telemetry reads
    armed: bool = False
    custom_mode: int = 4 << 16 | 3 << 24
    base_mode: int = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    landed_state: int = M.MAV_LANDED_STATE_ON_GROUND
    nav: NavSample | None = NavSample(1234, (10.0, -20.0, -5.0), (1.0, -2.0, 0.5), HALF_YAW, (0.1, -0.2, 0.3))
    nav_ok: bool = True
    board_ok: bool = True
    reference: Reference | None = Reference((10.0, -20.0, -6.0), (0.5, 0.0, 0.0), yaw_rad=0.6)
    origin: GeoOrigin | None = ORIGIN
    home_ned_m: tuple | None = (0.0, 0.0, 0.0)
    rotor_rad_s: tuple | None = (400.0, 401.0, 402.0, 403.0)
    errors: dict = field(default_factory=dict)


class StandInVehicle:
    """Records what the link passes on, answers every command ACCEPTED (as the autopilot's ``handle``)."""

    def __init__(self):
        self.outbox: list = []
        self.handled: list = []
        self.heartbeats: list[float] = []
        self.snapshot = Status()

    def handle(self, msg, sender, now_s):
        self.handled.append((msg.get_type(), sender))
        if msg.get_type() == "COMMAND_LONG":
            return [M.MAVLink_command_ack_message(msg.command, M.MAV_RESULT_ACCEPTED, 0, 0, *sender)]
        return []

    def gcs_heartbeat(self, now_s):
        self.heartbeats.append(now_s)

    def status(self):
        return self.snapshot


GCS = MavlinkCodec(255, 190)


def from_gcs(msg):
    """``msg`` as a ground station (255/190) would send it, decoded on our side."""
    return MavlinkCodec(1, 1).feed(GCS.encode(msg))[0]


def command(cmd, *params, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    return from_gcs(M.MAVLink_command_long_message(*target, cmd, 0, *p))


@pytest.fixture
def link():
    v = StandInVehicle()
    return GroundLink(v, v.status, 0.0, capabilities=M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, version="1.2.3"), v


def test_gcs_heartbeat_goes_to_the_vehicle_and_other_heartbeats_do_not(link):
    g, v = link
    assert g.receive(from_gcs(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3)), 5.0) == []
    assert g.receive(from_gcs(M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, 0, 3)), 6.0) == []
    assert v.heartbeats == [5.0]


def test_timesync_request_is_answered_with_our_clock_and_answers_are_not(link):
    g, _ = link
    out = g.receive(from_gcs(M.MAVLink_timesync_message(0, 777)), 2.5)
    assert len(out) == 1 and out[0].tc1 == 2_500_000_000 and out[0].ts1 == 777
    assert g.receive(from_gcs(M.MAVLink_timesync_message(5, 777)), 2.5) == []


def test_request_message_acks_then_sends_autopilot_version_with_honest_bits(link):
    g, _ = link
    ack, ver = g.receive(command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION), 1.0)
    assert ack.command == M.MAV_CMD_REQUEST_MESSAGE and ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert ver.capabilities == M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    assert ver.flight_sw_version == 1 << 24 | 2 << 16 | 3 << 8
    # A message we do not have is refused, not ignored.
    (ack,) = g.receive(command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_BATTERY_STATUS), 1.0)
    assert ack.result == M.MAV_RESULT_DENIED


def test_request_message_of_a_stream_sends_it_now(link):
    g, _ = link
    ack, msg = g.receive(command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION), 1.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED and msg.get_type() == "HOME_POSITION"


def test_set_message_interval_changes_the_rate_stops_and_restores(link):
    g, _ = link
    att = M.MAVLINK_MSG_ID_ATTITUDE

    def count(t0, t1, dt=0.001):
        n, t = 0, t0
        while t < t1:
            n += sum(1 for m in g.due(t) if type(m).id == att)
            t += dt
        return n

    assert abs(count(0.0, 2.0) - 2 * DEFAULT_RATES_HZ[att]) <= 1
    (ack,) = g.receive(command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, 200_000), 2.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert abs(count(2.0, 4.0) - 10) <= 1
    ack, reply = g.receive(command(M.MAV_CMD_GET_MESSAGE_INTERVAL, att), 4.0)
    assert reply.interval_us == 200_000
    g.receive(command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, -1), 4.0)
    assert count(4.0, 5.0) == 0
    g.receive(command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, 0), 5.0)
    assert abs(count(5.0, 6.0) - DEFAULT_RATES_HZ[att]) <= 1
    g.receive(command(M.MAV_CMD_SET_MESSAGE_INTERVAL, att, 1), 6.0)  # 1 us: capped
    assert abs(count(6.0, 7.0) - MAX_RATE_HZ) <= 1


@pytest.mark.parametrize("msg_id, interval", [(M.MAVLINK_MSG_ID_BATTERY_STATUS, 1e5),
                                              (M.MAVLINK_MSG_ID_HEARTBEAT, 1e5),
                                              (M.MAVLINK_MSG_ID_ATTITUDE, float("nan")),
                                              (M.MAVLINK_MSG_ID_ATTITUDE, -5.0)])
def test_set_message_interval_refuses_what_it_cannot_do(link, msg_id, interval):
    g, _ = link
    before = dict(g.interval_s)
    (ack,) = g.receive(command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval), 1.0)
    assert ack.result == M.MAV_RESULT_DENIED and g.interval_s == before


def test_other_messages_and_commands_go_to_the_vehicle_with_their_sender(link):
    g, v = link
    (ack,) = g.receive(command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 1.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    g.receive(from_gcs(M.MAVLink_param_request_list_message(1, 1)), 1.0)
    assert v.handled == [("COMMAND_LONG", (255, 190)), ("PARAM_REQUEST_LIST", (255, 190))]


def test_commands_for_another_system_are_not_answered(link):
    g, v = link
    assert g.receive(command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, target=(2, 1)), 1.0) == []
    assert g.receive(command(M.MAV_CMD_REQUEST_MESSAGE, 148, target=(1, 100)), 1.0) == []
    assert v.handled == []


def test_watch_only_answers_every_command_unsupported():
    g = GroundLink(None, Status, 0.0, capabilities=0)
    (ack,) = g.receive(command(M.MAV_CMD_NAV_TAKEOFF), 1.0)
    assert ack.result == M.MAV_RESULT_UNSUPPORTED and g.counters["commands_unsupported"] == 1
    assert g.receive(from_gcs(M.MAVLink_param_request_list_message(1, 1)), 1.0) == []


def telemetry(status) -> dict:
    g = GroundLink(None, lambda: status, 0.0, capabilities=0)
    return {m.get_type(): m for m in g.due(0.0)}


def test_first_batch_has_every_stream_and_the_numbers_follow_the_snapshot():
    t = telemetry(Status())
    assert set(t) == {"HEARTBEAT", "SYS_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                      "GLOBAL_POSITION_INT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION", "POSITION_TARGET_LOCAL_NED",
                      "EXTENDED_SYS_STATE", "ACTUATOR_OUTPUT_STATUS"}
    hb = t["HEARTBEAT"]
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_GENERIC, 4 << 16 | 3 << 24)
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert math.isclose(t["ATTITUDE"].yaw, 0.6, abs_tol=1e-6) and t["ATTITUDE"].time_boot_ms == 1234
    g = t["GLOBAL_POSITION_INT"]
    lat, lon, alt = ORIGIN.global_from_ned((10.0, -20.0, -5.0))
    assert (g.lat, g.lon, g.alt, g.relative_alt) == (round(lat * 1e7), round(lon * 1e7), 493000, 5000)
    assert (g.vx, g.vy, g.vz, g.hdg) == (100, -200, 50, round(math.degrees(0.6) * 100))
    assert t["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert list(t["ACTUATOR_OUTPUT_STATUS"].actuator[:5]) == [400.0, 401.0, 402.0, 403.0, 0.0]
    pt = t["POSITION_TARGET_LOCAL_NED"]
    assert (pt.z, pt.yaw) == (-6.0, pytest.approx(0.6))
    assert pt.type_mask & M.POSITION_TARGET_TYPEMASK_AX_IGNORE and not pt.type_mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    assert t["SYS_STATUS"].onboard_control_sensors_health & PREARM


def test_sys_status_health_follows_navigation_and_board():
    for nav_ok, board_ok in ((False, True), (True, False)):
        s = telemetry(Status(nav_ok=nav_ok, board_ok=board_ok))["SYS_STATUS"]
        h = s.onboard_control_sensors_health
        assert bool(h & M.MAV_SYS_STATUS_AHRS) is nav_ok
        assert bool(h & M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS) is board_ok
        assert not h & PREARM  # nobody may arm then
        assert s.onboard_control_sensors_present & M.MAV_SYS_STATUS_AHRS


def test_nothing_is_invented_before_navigation_or_without_origin():
    t = telemetry(Status(nav=None, origin=None, reference=None))
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION",
            "POSITION_TARGET_LOCAL_NED"}.isdisjoint(t)
    assert {"HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE"} <= set(t)


def test_armed_without_navigation_is_critical():
    hb = telemetry(Status(armed=True, nav_ok=False, base_mode=M.MAV_MODE_FLAG_SAFETY_ARMED | 1))["HEARTBEAT"]
    assert hb.system_status == M.MAV_STATE_CRITICAL and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_every_telemetry_message_encodes():
    codec = MavlinkCodec(1, 1)
    back = MavlinkCodec(255, 190)
    msgs = list(telemetry(Status()).values())
    got = back.feed(b"".join(codec.encode(m) for m in msgs))
    assert [m.get_type() for m in got] == [m.get_type() for m in msgs]


def test_version_number():
    assert version_number("0.1.0") == 1 << 16
    assert version_number("2.10.3rc1") == 2 << 24 | 10 << 16 | 3 << 8


def test_euler_from_quat_matches_known_rotations():
    c, s = math.cos(0.2), math.sin(0.2)
    assert euler_from_quat((c, s, 0.0, 0.0)) == pytest.approx((0.4, 0.0, 0.0))
    assert euler_from_quat((c, 0.0, s, 0.0)) == pytest.approx((0.0, 0.4, 0.0))


def test_a_new_home_is_sent_at_once():
    v = StandInVehicle()
    v.snapshot = Status(home_ned_m=None)
    g = GroundLink(v, v.status, 0.0, capabilities=0)
    assert "HOME_POSITION" not in {m.get_type() for m in g.due(0.0)}
    v.snapshot = Status(home_ned_m=(1.0, 2.0, -0.5))  # armed: home set, long before the 0.5 Hz stream's turn
    homes = [m for m in g.due(0.1) if m.get_type() == "HOME_POSITION"]
    assert len(homes) == 1 and (homes[0].x, homes[0].y, homes[0].z) == (1.0, 2.0, -0.5)
    assert all(m.get_type() != "HOME_POSITION" for m in g.due(0.2))  # once, then at its rate


def test_a_mode_change_is_told_at_once():
    v = StandInVehicle()
    g = GroundLink(v, v.status, 0.0, capabilities=0)
    assert "HEARTBEAT" in {m.get_type() for m in g.due(0.0)}
    assert "HEARTBEAT" not in {m.get_type() for m in g.due(0.1)}  # 1 Hz
    v.snapshot = Status(custom_mode=6 << 16, armed=True, base_mode=M.MAV_MODE_FLAG_SAFETY_ARMED | 1)  # OFFBOARD
    beats = [m for m in g.due(0.2) if m.get_type() == "HEARTBEAT"]
    assert len(beats) == 1 and beats[0].custom_mode == 6 << 16
    assert "HEARTBEAT" not in {m.get_type() for m in g.due(0.3)}
