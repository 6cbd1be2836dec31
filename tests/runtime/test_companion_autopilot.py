"""The companion flying the autopilot: a scripted flight is the same to the last bit, gain changes in flight
reach the log at their step and replay exactly, ``log gains`` writes the final set, an operator's flight
waits idle for the arm."""

from pymavlink.dialects.v20 import common as mavlink
from runtime_rig import Rig

from fcstack.app.logs import final_gains
from fcstack.cli import main
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.replay import replay
from fcstack.runtime.companion import Companion, FlightState
from fcstack.runtime.record import Recorder, open_log
from fcstack.sim.run import run_scenario
from fcstack.trajectory import make_reference
from fcstack.vehicle.autopilot import Autopilot
from fcstack.vehicle.modes import Mode
from fcstack.vehicle.params import AutopilotSettings

GCS = (255, 190)
DURATION_S = 2.0


def with_autopilot(rig: Rig, scripted: bool, duration_s: float = DURATION_S) -> Autopilot:
    """The rig's companion replaced by one that flies an autopilot (scripted: the scenario's trajectory)."""
    sc, old = rig.scenario, rig.comp
    ref = make_reference(sc.trajectory)
    ap = Autopilot(rig.vehicle, rig.controller.inner.gains, AutopilotSettings.for_vehicle(rig.vehicle), sc.control_hz,
                   None, ref if scripted else None, duration_s)
    rig.comp = Companion(rig.controller.inner, ref, duration_s if scripted else float("inf"), 0.0,
                         rig.vehicle.omega_max_rad_s, old.codec, lockstep=True, autopilot=ap)
    return ap


def fly_logged(rig: Rig, path, until_s: float) -> None:
    """Run the rig with the companion's flight log written to ``path`` (as ``fly`` writes it)."""
    ctrl = rig.controller.inner
    writer = open_log(path, "fly", {"control_hz": 250, "mode": "position", "structure": ctrl.structure},
                      {"vehicle.toml": rig.vehicle.source_text, "gains.toml": ctrl.gains.source_text}, True)
    rig.comp.tap = Recorder(writer, True, ctrl)
    rig.run(until_s)
    writer.close()


def param_set(name: str, value: float):
    return mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)


def test_a_scripted_flight_with_the_autopilot_gives_the_same_commands_bit_for_bit():
    rig = Rig(lockstep=True, scenario="case-b", duration_s=DURATION_S)
    ap = with_autopilot(rig, scripted=True)
    rig.run(10.0)
    s = rig.comp.summary()
    assert s["ok"], s["reason"]
    assert s["vehicle"]["mode"] == "disarmed" and ap.mode is Mode.DISARMED
    ref = run_scenario(load_vehicle(), load_gains(), load_scenario("case-b"), duration_s=DURATION_S)
    n = round(DURATION_S * 250) + 1
    assert len(rig.applied.commands) == n
    assert rig.applied.commands == ref.commands[:n]


def fly_with_gain_changes(tmp_path):
    """A 2 s scripted lockstep flight; a ground station changes two gains (at 0.5 s and 1 s) and is refused
    a third."""
    sets = {500: [("ATT_I_WN_R", 6.0)], 1000: [("POS_I_WN_Z", 0.3), ("ATT_O_WN_P", 200.0)]}
    answers = []

    def gcs(datagram, rig):  # the ground station speaks as the board's sample of that time goes out
        for name, value in sets.pop(rig.sample_stamp(datagram), ()):
            answers.append(ap.handle(param_set(name, value), GCS, rig.t))
        return (datagram,)

    rig = Rig(lockstep=True, scenario="hover", duration_s=DURATION_S, to_companion=gcs)
    ap = with_autopilot(rig, scripted=True)
    fly_logged(rig, tmp_path / "f.mcap", 10.0)
    assert answers[0] == answers[1] == [] and answers[2][0].param_value == 0.800000011920929  # refused: unchanged
    return rig, ap


def test_gain_changes_in_flight_are_logged_at_their_step_and_replay_exactly(tmp_path):
    rig, ap = fly_with_gain_changes(tmp_path)
    s = rig.comp.summary()
    assert s["ok"], s["reason"]
    assert rig.controller.inner.gains.attitude_inner.wn_rad_s == (6.0, 4.8, 4.8)
    assert rig.controller.inner.gains.position_inner.wn_rad_s[2] == 0.30000001192092896
    assert ap.errors == {"param_refused": 1}
    out = replay(tmp_path / "f.mcap")
    assert out["gain_changes"] == 2
    assert out["compared"] == out["samples"] > 400
    assert out["max_abs_diff_rad_s"] == 0.0
    # the changes acted: replayed with the logged gains throughout, the commands differ (hover at rest: a little)
    (tmp_path / "g.toml").write_text(load_gains().source_text)
    assert replay(tmp_path / "f.mcap", gains_path=str(tmp_path / "g.toml"))["max_abs_diff_rad_s"] > 0.0


def test_log_gains_writes_the_final_set_that_fly_gains_accepts(tmp_path):
    fly_with_gain_changes(tmp_path)
    res = final_gains(str(tmp_path / "f.mcap"), str(tmp_path / "final.toml"))
    assert res["changes"] == 2
    g = load_gains(str(tmp_path / "final.toml"))
    assert g.attitude_inner.wn_rad_s == (6.0, 4.8, 4.8)
    assert g.position_inner.wn_rad_s == (0.2, 0.2, 0.30000001192092896)
    assert g.position_outer == load_gains().position_outer
    # the command line: written once, never overwritten
    assert main(["log", "gains", str(tmp_path / "f.mcap"), "-o", str(tmp_path / "cli.toml")]) == 0
    assert load_gains(str(tmp_path / "cli.toml")) == g
    assert main(["log", "gains", str(tmp_path / "f.mcap"), "-o", str(tmp_path / "cli.toml")]) == 2


def test_an_operator_flight_waits_idle_then_arms_when_the_autopilot_does():
    rig = Rig(lockstep=True, scenario="hover", duration_s=30.0)
    ap = with_autopilot(rig, scripted=False)
    rig.run(1.0)
    assert rig.comp.state is FlightState.IDLE and not rig.commands
    assert ap.board_ok and ap.nav is not None
    ap.contact = True  # the hover scenario floats: let the pre-arm check take it as standing
    arm = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert ap.handle(arm, GCS, rig.t)[0].result == mavlink.MAV_RESULT_ACCEPTED
    rig.run(rig.t + 1.0)
    # lockstep runs as fast as it can: the 10 s on the ground without a takeoff (DISARM_GND_S) passed at once
    assert 2400 < len(rig.commands) < 2600
    assert ap.mode is Mode.DISARMED and "no takeoff within 10 s of arming: disarmed" in [
        e["text"] for e in rig.comp.stats.events]
    assert rig.comp.state is FlightState.IDLE and not rig.comp.done  # idle again, for the next arm
    s = rig.comp.summary()
    assert s["ok"] and s["vehicle"]["flights"] == 1


def test_a_ground_station_takes_over_a_scripted_flight_smoothly_and_ends_it():
    """Case B's spiral, taken over at 1 s with DO_SET_MODE HOLD: the reference goes on from the scripted one
    without a step, the flight outlives the script's 2 s, and a forced disarm ends it."""
    cmds = {1000: mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0),
            3000: mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0,
                                                       0, 0, 0),
            3500: mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0,
                                                       0, 0, 0, 0)}
    results, refs = {}, []

    def gcs(datagram, rig):
        stamp = rig.sample_stamp(datagram)
        if stamp in cmds:
            results[stamp] = ap.handle(cmds.pop(stamp), GCS, rig.t)[0].result
        if stamp is not None and ap.ref is not None:
            refs.append((stamp, ap.mode, ap.ref))
        return (datagram,)

    rig = Rig(lockstep=True, scenario="case-b", duration_s=DURATION_S, board_duration_s=10.0, to_companion=gcs)
    ap = with_autopilot(rig, scripted=True)
    rig.run(20.0)
    assert results == {1000: mavlink.MAV_RESULT_ACCEPTED, 3000: mavlink.MAV_RESULT_DENIED,
                       3500: mavlink.MAV_RESULT_ACCEPTED}
    s = rig.comp.summary()
    assert s["ok"] and s["reason"] == "disarmed by the autopilot"
    assert s["vehicle"]["refused"] == {"command_denied": 1}
    k = next(i for i, (_, mode, _) in enumerate(refs) if mode is Mode.HOLD)
    before, after = refs[k - 1][2], refs[k][2]
    dt = 1.0 / 250
    # one step apart: position moves by about v dt, velocity by at most the acceleration limit times dt
    assert all(abs(after.pos_ned_m[i] - before.pos_ned_m[i] - before.vel_ned_m_s[i] * dt) < 1e-3 for i in range(3))
    assert all(abs(after.vel_ned_m_s[i] - before.vel_ned_m_s[i]) < 0.05 for i in range(3))
    assert refs[-1][0] >= 3500 and len(rig.applied.commands) > 3.4 * 250


def test_operator_flights_on_the_ground_scenario_through_the_companion_and_the_board(tmp_path):
    """The re-armable board on the ground (real contact), the companion and the autopilot over MAVLink bytes in
    lockstep: arm -> takeoff to 3 m -> gain change -> hold -> land -> disarmed by touchdown -> idle -> arm again
    -> disarm; the log of both flights replays exactly."""
    def cmd(command, *p):
        p = list(p) + [0.0] * (7 - len(p))
        return mavlink.MAVLink_command_long_message(1, 1, command, 0, *p)

    arm = cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    script = [  # (when, what the ground station sends)
        (lambda: ap.mode is Mode.DISARMED and rig.comp.state is FlightState.IDLE, arm),
        (lambda: ap.mode is Mode.GROUND, cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)),
        (lambda: ap.mode is Mode.TAKEOFF and heights[-1] > 1.0, param_set("ATT_I_WN_R", 5.5)),
        (lambda: ap.mode is Mode.HOLD, cmd(mavlink.MAV_CMD_NAV_LAND)),
        (lambda: ap.mode is Mode.DISARMED and rig.comp.state is FlightState.IDLE, arm),
        (lambda: ap.mode is Mode.GROUND and rig.comp.state is FlightState.FLYING,
         cmd(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)),
    ]
    results, heights = [], []

    def gcs(datagram, rig):
        if rig.sample_stamp(datagram) is not None:
            heights.append(-rig.board.world.state.pos_ned_m[2])
            if script and script[0][0]():
                replies = ap.handle(script.pop(0)[1], GCS, rig.t)
                results.append(replies[0].result if replies else "param")
        return (datagram,)

    rig = Rig(lockstep=True, scenario="ground", duration_s=1.0, board_duration_s=float("inf"), to_companion=gcs)
    ap = with_autopilot(rig, scripted=False)
    fly_logged(rig, tmp_path / "op.mcap", 5.0)
    ok = mavlink.MAV_RESULT_ACCEPTED
    assert results == [ok, ok, "param", ok, ok, ok] and not script
    assert 2.8 < max(heights) < 3.5 and heights[-1] == 0.0  # 3.35 m measured: 12 % overshoot from idle rotors
    events = [e["text"] for e in rig.comp.stats.events]
    assert "landed: touchdown detected, disarming" in events
    assert rig.comp.state is FlightState.IDLE and ap.mode is Mode.DISARMED
    assert rig.comp.summary()["vehicle"]["flights"] == 2 and rig.board.world.on_ground
    out = replay(tmp_path / "op.mcap")
    assert out["gain_changes"] == 3  # a reset at each flight's start, the change in the first
    assert out["compared"] == out["samples"] > 1000 and out["max_abs_diff_rad_s"] == 0.0


def test_an_operator_session_stopped_while_idle_ends_normally():
    rig = Rig(lockstep=True, scenario="ground", duration_s=1.0, board_duration_s=float("inf"))
    with_autopilot(rig, scripted=False)
    rig.run(0.5)
    assert rig.comp.state is FlightState.IDLE
    rig.comp.abort(rig.t, "interrupted")
    assert rig.comp.done and rig.comp.exit_code == 0 and rig.comp.summary()["ok"]
