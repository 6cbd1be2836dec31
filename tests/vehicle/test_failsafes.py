"""Failsafes: ground station silent -> hold then land; geofence -> hold at the boundary then land;
offboard stream stopped -> hold. Each is a STATUSTEXT and a log event."""

from pymavlink.dialects.v20 import common as mavlink
from vehicle_helpers import GCS, acks, command, fly, make_autopilot, ready, texts

from fcstack.vehicle.modes import Mode
from fcstack.vehicle.params import AutopilotSettings

ARM, TAKEOFF = mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_TAKEOFF


def hovering(alt=5.0, **settings):
    ap = ready(make_autopilot(AutopilotSettings(**settings)))
    ap.gcs_heartbeat(0.0)
    assert acks(ap.handle(command(ARM, 1), GCS, 0.0)) == [0]
    assert acks(ap.handle(command(TAKEOFF, 0, 0, 0, 0, 0, 0, alt), GCS, 0.0)) == [0]
    now = t = 0.0
    while ap.mode is Mode.TAKEOFF and t < 30.0:
        ap.gcs_heartbeat(now)
        now, t = fly(ap, 0.5, now, t)
    assert ap.mode is Mode.HOLD
    ap.gcs_heartbeat(now)
    return ap, now, t


def test_ground_station_silent_holds_then_lands():
    ap, now, t = hovering(gcs_timeout_s=2.0, gcs_land_after_s=3.0)
    ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 3), GCS, now)  # an operator's hold: a GCS mode
    last = now
    now, t = fly(ap, 1.9, now, t)
    assert ap.mode is Mode.HOLD and not any("failsafe" in x for x in texts(ap))
    now, t = fly(ap, 0.2, now, t)
    assert any("failsafe: no ground-station heartbeat for 2.0 s" in x for x in texts(ap))
    assert ap.mode is Mode.HOLD and ("watchdog", texts(ap)[-1]) in ap.events
    now, t = fly(ap, 2.9, now, t)
    assert ap.mode is Mode.HOLD
    now, t = fly(ap, 0.2, now, t)
    assert ap.mode is Mode.LAND and "ground station still lost: land" in texts(ap)[-1]
    assert now - last > 5.0


def test_ground_station_loss_stops_a_mission_and_a_heartbeat_clears_it():
    ap, now, t = hovering(gcs_timeout_s=2.0, gcs_land_after_s=3.0)
    ap.handle(mavlink.MAVLink_mission_count_message(1, 1, 1, 0), GCS, now)
    ap.handle(mavlink.MAVLink_mission_item_int_message(1, 1, 0, mavlink.MAV_FRAME_LOCAL_NED,
                                                       mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, 300000, 0,
                                                       -5.0, 0), GCS, now)
    assert acks(ap.handle(command(mavlink.MAV_CMD_MISSION_START), GCS, now)) == [0]
    assert ap.mode is Mode.MISSION
    now, t = fly(ap, 2.1, now, t)
    assert ap.mode is Mode.HOLD  # fell back from the mission
    ap.gcs_heartbeat(now)
    assert texts(ap)[-1] == "ground station regained"
    now, t = fly(ap, 1.0, now, t)
    assert ap.mode is Mode.HOLD


def test_geofence_holds_at_the_boundary_then_lands():
    ap, now, t = hovering(fence_radius_m=20.0, fence_land_after_s=8.0)
    sp = mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                               40.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
    ap.handle(sp, GCS, now)
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0), GCS, now)) == [0]
    assert ap.mode is Mode.OFFBOARD
    while ap.mode is Mode.OFFBOARD and t < 60.0:
        ap.handle(sp, GCS, now)
        ap.gcs_heartbeat(now)
        now, t = fly(ap, 0.1, now, t)
    assert ap.mode is Mode.HOLD
    assert any("geofence:" in x and "hold at the boundary" in x for x in texts(ap))
    breach_t = t
    kind, hold_point, _ = ap._target
    assert kind == "pos" and abs(hold_point[0] - 0.98 * 20.0) < 0.5 and abs(hold_point[2] + 5.0) < 1e-9
    xs = []
    while ap.mode is Mode.HOLD and t < breach_t + 10.0:
        ap.gcs_heartbeat(now)
        now, t = fly(ap, 0.1, now, t)
        xs.append(ap.ref.pos_ned_m[0])
    assert ap.mode is Mode.LAND and 7.9 <= t - breach_t <= 8.2  # breached within the last 0.1 s chunk
    # it braked (at 5 m/s it overshoots by a few metres) and turned back to the boundary, not on to 40 m
    assert max(xs) < 28.0 and abs(xs[-1] - hold_point[0]) < 0.5


def test_offboard_stream_stopped_falls_back_to_hold():
    ap, now, t = hovering()
    sp = mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111000111,
                                                               0, 0, 0, 1.0, 0.0, 0.0, 0, 0, 0, 0, 0)  # 1 m/s north
    ap.handle(sp, GCS, now)
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0), GCS, now)) == [0]
    for _ in range(10):
        ap.handle(sp, GCS, now)
        ap.gcs_heartbeat(now)
        now, t = fly(ap, 0.1, now, t)
    assert ap.mode is Mode.OFFBOARD and ap.ref.vel_ned_m_s[0] > 0.3
    now, t = fly(ap, 0.35, now, t)  # 0.45 s since the last setpoint
    assert ap.mode is Mode.OFFBOARD
    now, t = fly(ap, 0.1, now, t)
    assert ap.mode is Mode.HOLD and "offboard setpoints stopped for 0.5 s: hold" in texts(ap)
    ap.gcs_heartbeat(now)
    now, t = fly(ap, 5.0, now, t)
    assert abs(ap.ref.vel_ned_m_s[0]) < 1e-6  # braked and holding


def test_unusable_setpoints_are_counted_and_reported():
    ap, now, t = hovering()
    bad = mavlink.MAVLink_set_position_target_local_ned_message(0, 1, 1, mavlink.MAV_FRAME_BODY_NED, 0, 1, 0, 0,
                                                                0, 0, 0, 0, 0, 0, 0, 0)
    ap.handle(bad, GCS, now)
    assert ap.errors["offboard_refused"] == 1 and "only MAV_FRAME_LOCAL_NED" in texts(ap)[-1]
    assert acks(ap.handle(command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0), GCS, now)) == [
        mavlink.MAV_RESULT_TEMPORARILY_REJECTED]
