"""The headline flight, from MAVSDK (the ``mavsdk`` wheel and its native library) against real ``fcstack sitl``
and ``fcstack fly`` processes on the ``ground`` scenario, in lockstep: connect, telemetry, parameters,
arm -> takeoff to 5 m -> a gain change in flight -> a 4-waypoint mission -> offboard position setpoints ->
land -> disarmed by touchdown detection; then the flight log replays exactly."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import pytest
from runtime_procs import ENV, REALTIME_ARGS, ROOT, Procs, free_udp_port

from fcstack.vehicle import params as P

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionNedYaw  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

pytestmark = pytest.mark.process

ORIGIN = (47.397742, 8.545594, 488.0)  # the ground scenario's [origin]
SQUARE_NE_M = ((6.0, 0.0), (6.0, 6.0), (0.0, 6.0), (0.0, 0.0))
GAIN = "POS_O_WN_X"
M_PER_DEG_LAT = 111_195.0


def wait_for(what: str, check, timeout_s: float = 90.0, every_s: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = check()
        if got:
            return got
        time.sleep(every_s)
    raise AssertionError(f"{what}: not within {timeout_s:g} s")


def waypoint(seq: int, north_m: float, east_m: float, alt_m: float) -> MissionItem:
    lat = ORIGIN[0] + north_m / M_PER_DEG_LAT
    lon = ORIGIN[1] + east_m / (M_PER_DEG_LAT * math.cos(math.radians(ORIGIN[0])))
    return MissionItem(seq=seq, frame=6, command=16, current=1 if seq == 0 else 0, autocontinue=1,
                       param1=0.0, param2=0.5, param3=0.0, param4=float("nan"),
                       x=round(lat * 1e7), y=round(lon * 1e7), z=alt_m, mission_type=0)


def test_mavsdk_flies_the_ground_scenario_and_the_log_replays_exactly(tmp_path):
    gcs_port = free_udp_port()
    log = tmp_path / "flight.mcap"
    with Procs() as ps:
        _, board = ps.sitl(tmp_path, "--scenario", "ground", "--lockstep")
        fly = ps.start("fly", "--connect", f"udpout:127.0.0.1:{board}", "--gcs", f"udpout:127.0.0.1:{gcs_port}",
                       "--log", str(log), "--json", "--quiet", *REALTIME_ARGS)
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            sdk.add_any_connection(f"udpin://127.0.0.1:{gcs_port}")
            system = sdk.first_autopilot(90.0)
            assert system is not None and system.is_connected() and 1 in system.component_ids()
            tel, action, param = Telemetry(system), Action(system), Param(system)
            wait_for("armable", lambda: tel.health().is_armable)
            assert not tel.armed() and tel.flight_mode() == FlightMode.HOLD
            assert tel.landed_state() == LandedState.ON_GROUND
            pos = wait_for("position", lambda: (p := tel.position()) and p.latitude_deg != 0 and p)
            assert pos.latitude_deg == pytest.approx(ORIGIN[0], abs=1e-6)
            assert pos.longitude_deg == pytest.approx(ORIGIN[1], abs=1e-6)
            assert abs(tel.attitude_euler().roll_deg) < 1.0

            every = param.get_all_params()
            names = {p.name for p in every.float_params} | {p.name for p in every.int_params}
            assert names == {spec.name for spec in P.PARAMS}
            gain_before = param.get_param_float(GAIN)

            # Lockstep runs faster than the wall clock MAVSDK waits and streams by: no disarm on the ground
            # meanwhile, and MAVSDK's wall-clock setpoint stream (slower still on a busy machine) is given
            # the longest offboard timeout (the 0.5 s fallback itself is tested in tests/vehicle).
            param.set_param_float("DISARM_GND_S", 0.0)
            param.set_param_float("OFB_TIMEOUT", 10.0)
            action.set_takeoff_altitude(5.0)
            action.arm()
            assert wait_for("armed", tel.armed)
            action.takeoff()
            wait_for("5 m up", lambda: tel.position().relative_altitude_m > 4.7)
            wait_for("hold after the takeoff", lambda: tel.flight_mode() == FlightMode.HOLD)

            param.set_param_float(GAIN, gain_before * 1.2)  # in flight: applied between two control steps
            assert param.get_param_float(GAIN) == pytest.approx(gain_before * 1.2, rel=1e-6)
            mission = MissionRaw(system)
            mission.upload_mission([waypoint(k, n, e, 5.0) for k, (n, e) in enumerate(SQUARE_NE_M)])
            mission.start_mission()
            # The plan flown (MISSION_CURRENT on the way), the autopilot holds at its end. In lockstep the whole
            # mission may take less wall time than MAVSDK's view of the mode needs to change twice, so the
            # MISSION mode itself is checked in the vehicle's events at the end.
            wait_for("the mission flown", lambda: (p := mission.mission_progress()).total == 4 and p.current >= 3,
                     timeout_s=120.0)
            wait_for("hold at the mission's end", lambda: tel.flight_mode() == FlightMode.HOLD, timeout_s=120.0)
            ned = tel.position_velocity_ned().position
            assert math.hypot(ned.north_m, ned.east_m) < 1.0 and abs(ned.down_m + 5.0) < 0.5

            # Offboard: the setpoint streamed (as an offboard client must), the vehicle goes there.
            offboard = Offboard(system)
            target = PositionNedYaw(north_m=2.0, east_m=-2.0, down_m=-4.0, yaw_deg=0.0)
            offboard.set_position_ned(target)
            offboard.start()
            wait_for("offboard mode", lambda: tel.flight_mode() == FlightMode.OFFBOARD)
            wait_for("the offboard setpoint", lambda: (p := tel.position_velocity_ned().position)
                     and math.dist((p.north_m, p.east_m, p.down_m), (2.0, -2.0, -4.0)) < 0.3)

            action.land()
            wait_for("disarmed by touchdown", lambda: not tel.armed(), timeout_s=180.0)
            wait_for("on the ground", lambda: tel.landed_state() == LandedState.ON_GROUND)  # EXTENDED_SYS_STATE, 1 Hz
        except Exception as e:
            fly.signal(signal.SIGTERM)
            _, summary = fly.finish(60)
            raise AssertionError(f"{e}; the vehicle's events: {[x['text'] for x in summary.get('events', [])]}") from e
        finally:
            sdk.destroy()
        fly.signal(signal.SIGTERM)
        rc, summary = fly.finish(60)
    events = [e["text"] for e in summary["events"]]
    for change in ("mode hold -> mission", "mode mission -> hold", "mode hold -> offboard", "mode offboard -> land"):
        assert change in events, (change, events)
    assert sum("mission item" in t and "reached" in t for t in events) == 4, events
    assert any("touchdown" in t for t in events), events
    assert any(GAIN in t for t in events), events
    assert summary["vehicle"]["flights"] == 1 and summary["vehicle"]["mode"] == "disarmed"
    assert summary["gcs"][f"udpout:127.0.0.1:{gcs_port}"]["gcs_heartbeats"] > 0
    assert rc == 130  # stopped by the operator's signal, after the flight
    replay = subprocess.run([sys.executable, "-m", "fcstack", "replay", str(log), "--json"], capture_output=True,
                            text=True, env=ENV, cwd=ROOT, timeout=300)
    assert replay.returncode == 0, replay.stderr
    assert json.loads(replay.stdout)["max_abs_diff_rad_s"] == 0.0
