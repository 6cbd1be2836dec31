"""Whatever a ground station sends, with whatever values, the vehicle answers or refuses it: no message
raises (in flight that would end the flight), the reference stays finite, every reply is a MAVLink frame."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink
from vehicle_helpers import acks, command, make_autopilot, nav_at, ready, texts

from fcstack.vehicle import params as P
from fcstack.vehicle.groundlink import AUTOPILOT_CAPABILITIES, GroundLink
from fcstack.vehicle.setpoint import PlanError

M = mavlink
NASTY = [0.0, 1.0, -1.0, 0.5, 10.0, 400.0, 1e6, 1e30, -1e30, math.nan, math.inf, -math.inf]
F = st.sampled_from(NASTY) | st.integers(0, 9).map(float) | st.floats(width=32)
I32 = st.integers(-2**31, 2**31 - 1)
COMMANDS = [M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
            M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_CHANGE_SPEED,
            M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_CONDITION_YAW]
NAMES = [spec.name for spec in P.PARAMS] + ["NO_SUCH", ""]
OUT = M.MAVLink(None, 1, 1)
IN = M.MAVLink(None, 255, 190)


def messages():
    cmd = st.sampled_from(COMMANDS) | st.integers(0, 65535)
    return st.one_of(
        st.builds(lambda c, p: M.MAVLink_command_long_message(1, 1, c, 0, *p), cmd, st.lists(F, min_size=7, max_size=7)),
        st.builds(lambda c, fr, p, x, y, z: M.MAVLink_command_int_message(1, 1, fr, c, 0, 0, *p, x, y, z),
                  cmd, st.integers(0, 20), st.lists(F, min_size=4, max_size=4), I32, I32, F),
        st.builds(lambda mask, fr, v: M.MAVLink_set_position_target_local_ned_message(0, 1, 1, fr, mask, *v),
                  st.integers(0, 65535), st.sampled_from([1, 7, 8, 9, 21]), st.lists(F, min_size=11, max_size=11)),
        st.builds(lambda n, v, t: M.MAVLink_param_set_message(1, 1, n.encode(), v, t), st.sampled_from(NAMES), F,
                  st.integers(0, 12)),
        st.builds(lambda n, i: M.MAVLink_param_request_read_message(1, 1, n.encode(), i), st.sampled_from(NAMES),
                  st.integers(-1, 40)),
        st.builds(lambda b, c: M.MAVLink_set_mode_message(1, b, c), st.integers(0, 255), st.integers(0, 2**32 - 1)),
        st.builds(lambda n: M.MAVLink_mission_count_message(1, 1, n, 0), st.integers(0, 8)),
        st.builds(lambda s, fr, c, p, x, y, z: M.MAVLink_mission_item_int_message(1, 1, s, fr, c, 0, 1, *p, x, y, z, 0),
                  st.integers(0, 8), st.integers(0, 12), cmd, st.lists(F, min_size=4, max_size=4), I32, I32, F),
        st.builds(lambda s: M.MAVLink_mission_set_current_message(1, 1, s), st.integers(0, 65535)),
        st.just(M.MAVLink_mission_clear_all_message(1, 1, 0)),
        st.builds(lambda a, b: M.MAVLink_timesync_message(a, b), st.integers(-2**63, 2**63 - 1), st.integers(0, 2**40)),
    )


def _as_received(msg):
    """The message as a link delivers it: framed by a ground station (255/190), decoded."""
    msg.pack(IN)
    return IN.decode(msg.get_msgbuf())


def _setpoint(x: float, y: float, z: float, mask: int = 0b0000111111111000):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, x, y, z,
                                                           0, 0, 0, 0, 0, 0, 0, 0)


def _waypoint(seq: int, north_m: float, east_m: float):
    return M.MAVLink_mission_item_int_message(1, 1, seq, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                              0, 0, 0, math.nan, int(north_m * 1e4), int(east_m * 1e4), -5.0, 0)


AIRBORNE = [(command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), 10),
            (command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, math.nan), 1000)]
STARTS = {
    "ground": [],
    "air": AIRBORNE,
    "offboard": AIRBORNE + [(_setpoint(2.0, 1.0, -5.0), 5), (_setpoint(2.0, 1.0, -5.0), 5),
                            (command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0), 20)],  # PX4's custom main mode 6
    "mission": AIRBORNE + [(M.MAVLink_mission_count_message(1, 1, 3, 0), 1), (_waypoint(0, 10, 0), 1),
                           (_waypoint(1, 10, 10), 1), (_waypoint(2, 0, 10), 1),
                           (command(M.MAV_CMD_MISSION_START), 200)],
}


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(messages(), st.integers(0, 60)), min_size=1, max_size=20), st.sampled_from(sorted(STARTS)))
@example([(command(M.MAV_CMD_DO_SET_MODE, math.nan), 0)], "ground")  # each of these once raised
@example([(command(M.MAV_CMD_DO_SET_MODE, 1.0, math.inf, 0.0), 0)], "air")
@example([(command(M.MAV_CMD_SET_MESSAGE_INTERVAL, math.nan, 1e5), 0)], "ground")
@example([(command(M.MAV_CMD_GET_MESSAGE_INTERVAL, -math.inf), 0)], "ground")
@example([(M.MAVLink_mission_clear_all_message(1, 1, 0), 0), (command(M.MAV_CMD_MISSION_START), 10)], "mission")
@example([(_setpoint(0.0, 0.0, 88572008.0, 0), 1)], "offboard")
@example([(_setpoint(0.0, 0.0, 9000.0, 0), 1)], "offboard")
def test_no_message_raises_and_the_reference_stays_finite(sequence, start):
    _fly(STARTS[start] + sequence)


def _fly(sequence):
    """A vehicle following its reference exactly, each message received and then ``steps`` periods flown;
    every reference finite and every reply packed. Returns (autopilot, link, time)."""
    ap = ready(make_autopilot())
    link = GroundLink(ap, ap.status, 0.0, capabilities=AUTOPILOT_CAPABILITIES)
    now = 0.0
    for msg, steps in sequence:
        for reply in link.receive(_as_received(msg), now):
            reply.pack(OUT)
        for _ in range(steps):
            ap.gcs_heartbeat(now)
            r = ap.ref
            ref = ap.reference(nav_at(r.pos_ned_m, r.vel_ned_m_s) if r is not None else ap.nav, now, now)
            values = [*ref.pos_ned_m, *ref.vel_ned_m_s, ref.thrust_n]
            for part in (ref.acc_ned_m_s2, ref.jerk_ned_m_s3, ref.euler_rad, (ref.yaw_rad,), (ref.yaw_rate_rad_s,)):
                values += [v for v in part or () if v is not None]
            assert all(map(math.isfinite, values)), ref
            now += ap.dt
        for reply in link.due(now) + ap.outbox:
            reply.pack(OUT)
        ap.outbox.clear()
    return ap, link, now


@pytest.mark.parametrize("cmd, params", [
    (M.MAV_CMD_DO_SET_MODE, (math.nan,)), (M.MAV_CMD_DO_SET_MODE, (1.0, 1e30)), (M.MAV_CMD_DO_SET_MODE, (1.0, 4.0, -1.0)),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, (math.nan, 1e5)), (M.MAV_CMD_SET_MESSAGE_INTERVAL, (math.inf, 1e5)),
    (M.MAV_CMD_GET_MESSAGE_INTERVAL, (-math.inf,)), (M.MAV_CMD_REQUEST_MESSAGE, (1e30,)),
])
def test_a_number_parameter_that_is_no_whole_number_in_range_is_denied(cmd, params):
    ap = ready(make_autopilot())
    link = GroundLink(ap, ap.status, 0.0, capabilities=AUTOPILOT_CAPABILITIES)
    assert acks(link.receive(_as_received(command(cmd, *params)), 0.0)) == [M.MAV_RESULT_DENIED]


def test_an_offboard_setpoint_beyond_the_navigation_limit_is_ignored():
    ap, link, now = _fly(STARTS["offboard"])
    assert ap.mode.value == "offboard"
    link.receive(_as_received(_setpoint(0.0, 0.0, 88572008.0)), now)
    assert ap.errors["offboard_refused"] == 1 and ap._setpoint[1] == (2.0, 1.0, -5.0)


def test_a_target_the_generator_cannot_plan_holds_where_the_reference_is():
    """ruckig refusing the profile (beyond its longest duration, say) stops the reference where it is,
    says so and counts it, instead of ending the flight."""
    ap, link, now = _fly(STARTS["mission"])
    before = ap.ref.pos_ned_m
    real_step, calls = ap.gen.step, []

    def step_once_failing():
        calls.append(1)
        if len(calls) == 1:
            raise PlanError("setpoint generator: ruckig failed (Result.ErrorTrajectoryDuration)")
        return real_step()

    ap.gen.step = step_once_failing
    ref = ap.reference(nav_at(before), now, now)
    assert all(map(math.isfinite, ref.pos_ned_m)) and math.dist(ref.pos_ned_m, before) < 0.1
    assert ap.errors["target_refused"] == 1 and ap._target[1] == before
    assert any("ruckig failed" in t and "holding" in t for t in texts(ap))


def test_a_mission_cleared_while_it_flies_is_not_started_again():
    ap, link, now = _fly(STARTS["mission"])
    link.receive(_as_received(M.MAVLink_mission_clear_all_message(1, 1, 0)), now)
    assert acks(link.receive(_as_received(command(M.MAV_CMD_MISSION_START)), now)) == [M.MAV_RESULT_DENIED]
    assert ap.mode.value == "mission" and len(ap.mission.plan) == 3  # the plan flown goes on
