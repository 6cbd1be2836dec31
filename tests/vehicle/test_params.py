"""The parameter table and protocol: names, values, and every refusal answered with the unchanged value."""

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink
from vehicle_helpers import GCS, make_autopilot, texts

from fcstack.vehicle import params as P

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def param_set(name: str, value: float, ptype: int = REAL32):
    return mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, ptype)


def values(replies) -> list[tuple[str, float]]:
    return [(P.param_id(r.param_id), r.param_value) for r in replies if type(r).id == mavlink.MAVLINK_MSG_ID_PARAM_VALUE]


def test_the_table_names_every_gain_and_setting_once_within_16_characters():
    names = [p.name for p in P.PARAMS]
    assert len(names) == len(set(names))
    assert all(len(n) <= P.PARAM_ID_LEN and n == n.upper() for n in names)
    gains_fields = {p.key[1] for p in P.PARAMS if p.group == "gains"}
    assert gains_fields == {"position_outer", "position_inner", "attitude_outer", "attitude_inner", "diff_position_wn",
                            "diff_velocity_wn", "diff_quaternion_wn", "diff_rate_wn", "diff_zeta",
                            "heading_min_speed_m_s"}
    settings_fields = {p.key[1] for p in P.PARAMS if p.key[0] == "settings"}
    assert settings_fields == set(P.AutopilotSettings.__dataclass_fields__)


def test_request_list_sends_every_value_with_index_and_count():
    ap = make_autopilot()
    replies = ap.handle(mavlink.MAVLink_param_request_list_message(1, 1), GCS, 0.0)
    assert len(replies) == len(P.PARAMS)
    assert [r.param_index for r in replies] == list(range(len(P.PARAMS)))
    assert all(r.param_count == len(P.PARAMS) and r.param_type == REAL32 for r in replies)
    got = dict(values(replies))
    assert got["ATT_I_WN_R"] == pytest.approx(ap.gains.attitude_inner.wn_rad_s[0])
    assert got["POS_O_ZETA_Z"] == pytest.approx(ap.gains.position_outer.zeta[2])
    assert got["MOT_OMEGA_MAX"] == pytest.approx(ap.vehicle.omega_max_rad_s)
    read = ap.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"DIFF_RATE_WN", -1), GCS, 0.0)
    assert values(read) == [("DIFF_RATE_WN", pytest.approx(ap.gains.diff_rate_wn))]
    by_index = ap.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"", 3), GCS, 0.0)
    assert values(by_index)[0][0] == P.PARAMS[3].name


def test_an_accepted_gain_change_waits_for_the_companion_and_tells_every_ground_station():
    ap = make_autopilot()
    assert ap.handle(param_set("ATT_I_WN_R", 5.5), GCS, 0.0) == []
    assert values(ap.outbox) == [("ATT_I_WN_R", 5.5)]
    gains, changes = ap.take_gains()
    assert gains.attitude_inner.wn_rad_s == (5.5, 4.8, 4.8) and changes == {"ATT_I_WN_R": 5.5}
    assert ap.take_gains() is None
    assert ap.errors == {}


@pytest.mark.parametrize(("name", "value", "why"), [
    ("ATT_I_WN_R", math.nan, "not a finite number"),
    ("ATT_I_WN_R", math.inf, "not a finite number"),
    ("ATT_I_WN_R", -1.0, "outside"),
    ("LND_SPEED", 50.0, "outside"),
    ("FS_GCS_ENABLE", 0.5, "must be 0 or 1"),
    ("MOT_OMEGA_MAX", 900.0, "read-only"),
    ("ATT_O_WN_R", 200.0, "linearized y/roll loop unstable"),  # in range, but it destabilizes the cascade
    ("ATT_I_ZETA_P", 0.001, "unstable"),
])
def test_a_refused_set_answers_the_unchanged_value_and_is_counted(name, value, why):
    ap = make_autopilot()
    before = P.value_of(P.BY_NAME[name], ap.gains, ap.settings, ap.vehicle)
    gains, settings = ap.gains, ap.settings
    replies = ap.handle(param_set(name, value), GCS, 0.0)
    assert values(replies) == [(name, pytest.approx(before))]
    assert ap.gains is gains and ap.settings is settings and ap.pending_gains is None
    assert ap.errors["param_refused"] == 1
    assert why in texts(ap)[-1]


def test_unknown_name_and_wrong_type_are_refused():
    ap = make_autopilot()
    assert ap.handle(param_set("NO_SUCH_PARAM", 1.0), GCS, 0.0) == []
    assert ap.errors["param_unknown"] == 1 and "no such parameter" in texts(ap)[-1]
    replies = ap.handle(param_set("LND_SPEED", 1.0, mavlink.MAV_PARAM_TYPE_INT32), GCS, 0.0)
    assert values(replies) == [("LND_SPEED", 0.5)] and ap.errors["param_refused"] == 1
    assert ap.handle(mavlink.MAVLink_param_request_read_message(1, 1, b"NOPE", -1), GCS, 0.0) == []
    assert ap.errors["param_unknown"] == 2


def test_setting_the_value_read_back_changes_nothing():
    ap = make_autopilot()
    g = ap.gains
    wire = P.float32(g.position_outer.wn_rad_s[0])  # 0.05 is not a float32
    assert values(ap.handle(param_set("POS_O_WN_X", wire), GCS, 0.0)) == [("POS_O_WN_X", wire)]
    assert ap.gains is g and ap.pending_gains is None


def test_a_setting_change_takes_effect():
    ap = make_autopilot()
    ap.handle(param_set("MIS_TAKEOFF_ALT", 7.0), GCS, 0.0)
    assert ap.settings.takeoff_alt_m == 7.0 and ap.pending_gains is None
    ap.handle(param_set("SP_VEL_XY", 2.0), GCS, 0.0)
    assert ap.gen.limits.vel_xy_m_s == 2.0
