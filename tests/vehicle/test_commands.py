"""Each command's accept and refuse path: COMMAND_ACK, the STATUSTEXT reason, the counters."""

import math

from pymavlink.dialects.v20 import common as mavlink
from vehicle_helpers import GCS, acks, command, fly, make_autopilot, nav_at, ready, texts

from fcstack.vehicle.modes import CUSTOM_MODE, Mode

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
DENIED, LATER, OK = mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_ACCEPTED


def armed(**kw):
    ap = ready(make_autopilot(**kw))
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [OK]
    ap.gcs_heartbeat(0.0)
    return ap


def test_arm_with_navigation_missing_is_refused_and_counted():
    ap = make_autopilot()
    ap.board_ok = True
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [LATER]
    assert ap.mode is Mode.DISARMED and ap.errors["command_denied"] == 1
    assert any("arm refused: no navigation" in t for t in texts(ap))
    ap.observe(nav_at(), 0.0)
    assert acks(ap.handle(command(ARM, 1), GCS, 1.0)) == [LATER]  # the sample is 1 s old


def test_arm_refusals_board_moving_tilted():
    ap = make_autopilot()
    ap.observe(nav_at(), 0.0)
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [LATER]
    assert "no board heartbeat" in texts(ap)[-1]
    ap.board_ok = True
    ap.observe(nav_at(vel=(1.0, 0.0, 0.0)), 0.0)
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [DENIED]
    assert "not on the ground" in texts(ap)[-1]
    s = math.sin(math.radians(10.0))  # 20 degrees of roll
    ap.observe(nav_at(q=(math.cos(math.radians(10.0)), s, 0.0, 0.0)), 0.0)
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [DENIED]
    assert "not level (tilt 20.0 deg" in texts(ap)[-1]
    ap.observe(nav_at(nav_at().pos_ned_m, nav_at().vel_ned_m_s, (math.nan, 0.0, 0.0, 0.0)), 0.0)
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [DENIED]
    assert "navigation unhealthy" in texts(ap)[-1]
    assert ap.errors["command_denied"] == 4 and ap.mode is Mode.DISARMED


def test_takeoff_while_disarmed_is_denied():
    ap = ready(make_autopilot())
    assert acks(ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0), GCS, 0.0)) == [DENIED]
    assert "takeoff refused: disarmed" in texts(ap)[-1] and ap.mode is Mode.DISARMED


def test_takeoff_climbs_to_the_altitude_then_holds():
    ap = armed()
    assert acks(ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0), GCS, 0.0)) == [OK]
    assert ap.mode is Mode.TAKEOFF and ap.status().custom_mode == CUSTOM_MODE[Mode.TAKEOFF]
    for k in range(12):
        ap.gcs_heartbeat(k)
        fly(ap, 1.0, float(k), float(k))
    assert ap.mode is Mode.HOLD
    assert abs(ap.ref.pos_ned_m[2] + 5.0) < 0.05
    assert any("takeoff complete at 5.0 m" in t for t in texts(ap))


def test_takeoff_without_altitude_uses_mis_takeoff_alt_and_refuses_above_the_fence():
    ap = armed()
    assert acks(ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, 500.0), GCS, 0.0)) == [DENIED]
    assert "not within 0..50 m" in texts(ap)[-1]
    assert acks(ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan), GCS, 0.0)) == [OK]
    assert ap._takeoff_target[2] == -2.5


def test_disarm_in_the_air_needs_the_force_code():
    ap = armed()
    ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0), GCS, 0.0)
    for k in range(4):
        ap.gcs_heartbeat(k)
        fly(ap, 1.0, float(k), float(k))
    assert acks(ap.handle(command(ARM, 0), GCS, 4.0)) == [DENIED]
    assert "disarm refused: in the air" in texts(ap)[-1] and ap.want_armed
    assert acks(ap.handle(command(ARM, 0, 21196), GCS, 4.0)) == [OK]
    assert ap.mode is Mode.DISARMED and not ap.want_armed


def test_disarm_on_the_ground_is_accepted():
    ap = armed()
    assert acks(ap.handle(command(ARM, 0), GCS, 0.0)) == [OK]
    assert ap.mode is Mode.DISARMED


def test_set_mode_and_mission_start_refusals_and_unsupported_commands():
    ap = armed()
    # DO_SET_MODE MISSION without a mission
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 4), GCS, 0.0)) == [DENIED]
    assert "no mission uploaded" in texts(ap)[-1]
    assert acks(ap.handle(command(mavlink.MAV_CMD_MISSION_START), GCS, 0.0)) == [DENIED]
    # OFFBOARD without a setpoint stream
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0), GCS, 0.0)) == [LATER]
    # a mode the vehicle does not have (PX4 POSCTL)
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 3, 0), GCS, 0.0)) == [DENIED]
    n = ap.errors["command_denied"]
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500), GCS, 0.0)) == [mavlink.MAV_RESULT_UNSUPPORTED]
    assert ap.errors["command_unsupported"] == 1 and ap.errors["command_denied"] == n


def test_hold_from_the_mode_command_and_land_touchdown_disarms():
    ap = armed()
    ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0), GCS, 0.0)
    now = t = 0.0
    for _ in range(3):
        ap.gcs_heartbeat(now)
        now, t = fly(ap, 1.0, now, t)
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 3), GCS, now)) == [OK]
    assert ap.mode is Mode.HOLD
    assert acks(ap.handle(command(mavlink.MAV_CMD_NAV_LAND), GCS, now)) == [OK]
    assert ap.mode is Mode.LAND
    # the vehicle follows the descent to the ground at z = 0 and stops there
    z = ap.ref.pos_ned_m[2]
    for _ in range(int(20 / ap.dt)):
        ref = ap.reference(nav_at((0.0, 0.0, min(z, 0.0)), (0.0, 0.0, 0.5 if z < 0.0 else 0.0)), t, now)
        z, t, now = ref.pos_ned_m[2], t + ap.dt, now + ap.dt
        if ap.mode is Mode.DISARMED:
            break
    assert ap.mode is Mode.DISARMED
    assert any("landed: touchdown detected" in x for x in texts(ap))
