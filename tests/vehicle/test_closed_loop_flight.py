"""A whole operator flight in-process on the ground scenario (plant with ground contact + controller +
autopilot, no sockets): arm -> takeoff to 5 m -> a 4-waypoint mission -> a gain change -> land -> disarmed
by touchdown detection from navigation alone, with tracking bounds on the true state."""

import math

from pymavlink.dialects.v20 import common as mavlink
from vehicle_helpers import GCS, acks, command

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.vehicle.autopilot import Autopilot
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.modes import Mode
from fcstack.vehicle.params import AutopilotSettings
from sitl.world import World

SQUARE = ((6.0, 0.0), (6.0, 6.0), (0.0, 6.0), (0.0, 0.0))


class Flight:
    def __init__(self):
        vehicle, gains, self.scenario = load_vehicle(), load_gains(), load_scenario("ground")
        self.world = World(vehicle, self.scenario)
        self.ctrl = TlcController(vehicle, gains, self.scenario.control_hz, "position")
        self.ap = Autopilot(vehicle, gains, AutopilotSettings.for_vehicle(vehicle), self.scenario.control_hz,
                            GeoOrigin(*self.scenario.geodetic_origin))
        self.ap.board_ok = True
        self.t = 0.0
        self.steps = 0
        self.err_max = {}  # mode -> largest |true position - reference| seen in it
        self.zero = (0.0, 0.0, 0.0, 0.0)

    def run(self, seconds: float, until=None) -> None:
        ap, world = self.ap, self.world
        for _ in range(round(seconds * self.scenario.control_hz)):
            ap.gcs_heartbeat(self.t)
            nav = world.sample()
            ap.observe(nav, self.t)
            if ap.want_armed:  # as the companion does it
                taken = ap.take_gains()
                if taken is not None:
                    self.ctrl.set_gains(taken[0])
                ref = ap.reference(nav, self.t, self.t)
                if ap.mode is Mode.GROUND:  # rotors idle until the takeoff
                    world.advance(self.zero)
                    self.t += 1.0 / self.scenario.control_hz
                    continue
                cmd = self.ctrl.step(nav, ref, self.t)
                e = math.dist(world.state.pos_ned_m, ref.pos_ned_m)
                self.err_max[ap.mode] = max(self.err_max.get(ap.mode, 0.0), e)
            else:
                cmd = self.zero
            world.advance(cmd)
            self.t += 1.0 / self.scenario.control_hz
            self.steps += 1
            if until is not None and until():
                return


def mission_items():
    items = []
    for seq, (n, e) in enumerate(SQUARE):
        items.append(mavlink.MAVLink_mission_item_int_message(1, 1, seq, mavlink.MAV_FRAME_LOCAL_NED,
                                                              mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.5, 0.0,
                                                              math.nan, round(n * 1e4), round(e * 1e4), -5.0, 0))
    return items


def test_arm_takeoff_mission_gain_change_land_disarm():
    f = Flight()
    ap = f.ap
    f.run(0.5)
    assert acks(ap.handle(command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1), GCS, f.t)) == [0]
    f.run(0.5)
    assert ap.mode is Mode.GROUND and f.world.on_ground
    assert acks(ap.handle(command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0), GCS, f.t)) == [0]
    f.run(20.0, until=lambda: ap.mode is Mode.HOLD)
    assert ap.mode is Mode.HOLD and abs(f.world.state.pos_ned_m[2] + 5.0) < 0.3
    items = mission_items()
    replies = ap.handle(mavlink.MAVLink_mission_count_message(1, 1, len(items), 0), GCS, f.t)
    for it in items:
        replies = ap.handle(it, GCS, f.t)
    assert replies[-1].type == mavlink.MAV_MISSION_ACCEPTED
    assert acks(ap.handle(command(mavlink.MAV_CMD_MISSION_START), GCS, f.t)) == [0]
    f.run(10.0, until=lambda: any(type(m).id == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED for m in ap.outbox))
    # a gain change in flight, between two steps
    set_ = mavlink.MAVLink_param_set_message(1, 1, b"ATT_I_WN_R", 5.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert ap.handle(set_, GCS, f.t) == []
    f.run(40.0, until=lambda: ap.mode is not Mode.MISSION)
    assert f.ctrl.gains.attitude_inner.wn_rad_s == (5.5, 4.8, 4.8)
    reached = [m.seq for m in ap.outbox if type(m).id == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED]
    assert reached == [0, 1, 2, 3] and ap.mode is Mode.HOLD
    assert math.dist(f.world.state.pos_ned_m, (0.0, 0.0, -5.0)) < 0.5
    assert acks(ap.handle(command(mavlink.MAV_CMD_NAV_LAND), GCS, f.t)) == [0]
    f.run(40.0, until=lambda: ap.mode is Mode.DISARMED)
    assert ap.mode is Mode.DISARMED and f.world.on_ground
    assert any("landed: touchdown detected, disarming" in text for _, text in ap.events)
    # Largest true-position error against the reference, per mode (measured with the paper's gains: takeoff
    # 0.58 m from rotors spinning up from idle, mission 0.91 m at up to 5 m/s, hold and land 0.45 m).
    err = f.err_max
    assert err[Mode.TAKEOFF] < 0.8 and err[Mode.MISSION] < 1.2 and err[Mode.HOLD] < 0.6 and err[Mode.LAND] < 0.6
