"""The mission protocol: upload, download, clear, and every bad upload refused with the plan unchanged."""

import math

from pymavlink.dialects.v20 import common as mavlink
from vehicle_helpers import GCS, ORIGIN, acks, command, make_autopilot, ready, texts

from fcstack.vehicle.modes import Mode

WP, TAKEOFF, LAND = mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LOCAL = mavlink.MAV_FRAME_LOCAL_NED


def item(seq, cmd=WP, frame=LOCAL, x=0.0, y=0.0, z=-5.0, p1=0.0, p2=0.0, p4=math.nan):
    if frame == LOCAL:
        xi, yi = round(x * 1e4), round(y * 1e4)
    else:
        lat, lon, _ = ORIGIN.global_from_ned((x, y, 0.0))
        xi, yi = round(lat * 1e7), round(lon * 1e7)
    return mavlink.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, p4, xi, yi, z, 0)


def upload(ap, items, now_s=0.0):
    """Send the count and each item as requested; every reply in order."""
    replies = ap.handle(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0), GCS, now_s)
    out = list(replies)
    for it in items:
        if not replies or type(replies[-1]).id != mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT:
            break
        assert replies[-1].seq == it.seq
        replies = ap.handle(it, GCS, now_s)
        out += replies
    return out


def result(replies):
    acks_ = [r.type for r in replies if type(r).id == mavlink.MAVLINK_MSG_ID_MISSION_ACK]
    return acks_[-1] if acks_ else None


def plan4():
    return [item(0, TAKEOFF, z=-5.0), item(1, x=10.0, z=-5.0), item(2, x=10.0, y=10.0, z=-5.0, p1=1.0),
            item(3, x=0.0, y=10.0, z=-5.0), item(4, LAND)]


def test_upload_and_download_round_trip():
    ap = make_autopilot()
    assert result(upload(ap, plan4())) == mavlink.MAV_MISSION_ACCEPTED
    assert len(ap.mission.plan) == 5
    count = ap.handle(mavlink.MAVLink_mission_request_list_message(1, 1, 0), GCS, 0.0)
    assert count[0].count == 5
    got = ap.handle(mavlink.MAVLink_mission_request_int_message(1, 1, 2, 0), GCS, 0.0)[0]
    assert (got.seq, got.command, got.x, got.y, got.param1) == (2, WP, 100000, 100000, 1.0)
    # fence and rally lists are empty
    assert ap.handle(mavlink.MAVLink_mission_request_list_message(1, 1, 1), GCS, 0.0)[0].count == 0


def test_global_relative_frame_goes_through_the_origin():
    ap = make_autopilot()
    assert result(upload(ap, [item(0, frame=REL, x=30.0, y=-20.0, z=7.0)])) == mavlink.MAV_MISSION_ACCEPTED
    n, e, d = ap.mission.plan[0].pos_ned_m(ORIGIN, (0.0, 0.0, -1.0))
    assert abs(n - 30.0) < 0.02 and abs(e + 20.0) < 0.02 and d == -8.0  # 7 m above a home 1 m up


def test_bad_uploads_are_refused_and_leave_the_plan():
    ap = make_autopilot()
    upload(ap, plan4())
    plan = ap.mission.plan
    # a sequence gap
    ap.handle(mavlink.MAVLink_mission_count_message(1, 1, 3, 0), GCS, 0.0)
    ap.handle(item(0), GCS, 0.0)
    assert result(ap.handle(item(2), GCS, 0.0)) == mavlink.MAV_MISSION_INVALID_SEQUENCE
    # an item it cannot fly (DO_CHANGE_SPEED)
    assert result(upload(ap, [item(0), item(1, cmd=mavlink.MAV_CMD_DO_CHANGE_SPEED)])) == mavlink.MAV_MISSION_UNSUPPORTED
    # a frame it cannot use (body frame)
    assert result(upload(ap, [item(0, frame=mavlink.MAV_FRAME_BODY_FRD)])) == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    # a negative hold time
    assert result(upload(ap, [item(0, p1=-1.0)])) == mavlink.MAV_MISSION_INVALID_PARAM1
    assert ap.mission.plan is plan
    assert ap.errors["mission_refused"] == 4
    assert "upload refused, plan unchanged" in texts(ap)[-1]
    # an item without an upload in progress
    assert result(ap.handle(item(0), GCS, 0.0)) == mavlink.MAV_MISSION_OPERATION_CANCELLED


def test_global_frames_need_the_origin():
    ap = make_autopilot(origin=None)
    assert result(upload(ap, [item(0, frame=mavlink.MAV_FRAME_LOCAL_NED)])) == mavlink.MAV_MISSION_ACCEPTED
    lat_item = mavlink.MAVLink_mission_item_int_message(1, 1, 0, REL, WP, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 5.0, 0)
    assert result(upload(ap, [lat_item])) == mavlink.MAV_MISSION_UNSUPPORTED_FRAME


def test_clear_all_and_a_stalled_upload():
    ap = make_autopilot()
    upload(ap, plan4())
    assert result(ap.handle(mavlink.MAVLink_mission_clear_all_message(1, 1, 0), GCS, 0.0)) == mavlink.MAV_MISSION_ACCEPTED
    assert ap.mission.plan == ()
    ap.handle(mavlink.MAVLink_mission_count_message(1, 1, 2, 0), GCS, 0.0)
    ap.tick(10.0)
    assert not ap.mission.uploading and "abandoned" in texts(ap)[-1]


def test_upload_while_flying_a_mission_replaces_it_only_when_started():
    ap = ready(make_autopilot())
    upload(ap, plan4())
    ap.gcs_heartbeat(0.0)
    assert acks(ap.handle(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), GCS, 0.0)) == [0]
    assert acks(ap.handle(command(mavlink.MAV_CMD_MISSION_START), GCS, 0.0)) == [0]
    assert ap.mode is Mode.MISSION
    flown = ap.mission.plan
    assert result(upload(ap, [item(0, x=3.0), item(1, x=6.0)])) == mavlink.MAV_MISSION_ACCEPTED
    assert ap.mission.plan is flown and len(ap.mission.pending) == 2
    assert acks(ap.handle(command(mavlink.MAV_CMD_MISSION_START), GCS, 0.0)) == [0]
    assert len(ap.mission.plan) == 2 and ap.mission.pending is None
    assert ap._mi_target == (3.0, 0.0, -5.0)
