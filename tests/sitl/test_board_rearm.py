"""The re-armable board on the ground scenario, sans-I/O on a fake clock: arm -> fly -> disarm (rotors
stop, the vehicle falls and rests under physics) -> arm again, any number of times, in lockstep and in
real time; the disarmed board keeps the physics running one period per wall period (lockstep too), the
watchdogs disarm it instead of ending the run, and airborne scenarios still end at the disarm."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_scenario, load_vehicle
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from sitl.board import TRANSITIONS, BoardCore, BoardEvent, BoardState

VEHICLE = load_vehicle()
GROUND = load_scenario("ground")
PERIOD_S = 1.0 / GROUND.control_hz
PERIOD_MS = 1000 // GROUND.control_hz
_F32 = struct.Struct("<f")
CLIMB = (_F32.unpack(_F32.pack(1.15 * VEHICLE.hover_omega_rad_s))[0],) * 4  # as float32 on the wire


class Companion:
    """Just enough of a companion: frames out, what the board sent decoded, a fake clock."""

    def __init__(self, board: BoardCore, now_s: float = 0.0):
        self.board, self.now = board, now_s
        self.codec = MavlinkCodec(*COMPANION, peer=BOARD)
        self.stamps: list[int] = []  # every navigation sample's stamp, in order
        self.armed_flags: list[bool] = []
        self.statustexts: list[str] = []

    def drain(self) -> None:
        for data in self.board.outbox:
            for msg in self.codec.feed(data):
                mid = type(msg).id
                if mid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                    self.stamps.append(msg.time_boot_ms)
                elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                    self.armed_flags.append(bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED))
                elif mid == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
                    self.statustexts.append(msg.text)
        self.board.outbox.clear()

    def send(self, data: bytes, dt_s: float = 0.0005) -> None:
        self.now += dt_s
        self.board.receive(data, self.now)
        self.drain()

    def poll(self, seconds: float) -> None:
        """Wall time passes with nothing sent (but heartbeats), polled every millisecond."""
        end = self.now + seconds
        next_hb = self.now
        while self.now < end:
            self.now += 0.001
            if self.now >= next_hb:
                self.board.receive(self.codec.heartbeat(mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                        mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0), self.now)
                next_hb += 1.0
            self.board.poll(self.now)
            self.drain()

    def arm(self, arm: bool = True) -> None:
        self.send(self.codec.command_long_arm(arm, *BOARD))

    def command(self, omega) -> None:
        self.send(self.codec.actuator_output_status(self.board.pending_ms, omega))

    def fly_lockstep(self, seconds: float, omega) -> None:
        for _ in range(round(seconds / PERIOD_S)):
            self.command(omega)

    def fly_real_time(self, seconds: float, omega) -> None:
        """A command for the latest sample every period of wall time."""
        for _ in range(round(seconds / PERIOD_S)):
            for _ in range(4):
                self.now += PERIOD_S / 4
                self.board.poll(self.now)
                self.drain()
            self.command(omega)


def started(lockstep: bool) -> Companion:
    board = BoardCore(VEHICLE, GROUND, lockstep, 0.0)
    c = Companion(board)
    c.poll(0.01)
    assert board.state is BoardState.DISARMED and board.world.on_ground
    return c


def flown_and_disarmed(lockstep: bool, seconds: float) -> tuple[Companion, BoardCore]:
    c = started(lockstep)
    c.arm()
    (c.fly_lockstep if lockstep else c.fly_real_time)(seconds, CLIMB)
    c.arm(False)
    return c, c.board


def z(c: Companion) -> float:
    return c.board.world.state.pos_ned_m[2]


def at_rest_on_the_ground(c: Companion) -> bool:
    x = c.board.world.state
    return c.board.world.on_ground and x.pos_ned_m[2] == 0.0 and x.vel_ned_m_s == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "real-time"])
def test_arm_fly_disarm_fall_rest_and_arm_again_three_times(lockstep):
    c = started(lockstep)
    b = c.board
    fly = c.fly_lockstep if lockstep else c.fly_real_time
    for cycle in range(3):
        c.arm()
        assert b.armed and c.armed_flags[-1]
        fly(1.0, CLIMB)
        assert z(c) < -0.2, "it took off"
        c.arm(False)
        assert b.state is BoardState.IDLE and not b.done and c.armed_flags[-1] is False
        assert b.cmd == (0.0, 0.0, 0.0, 0.0)
        tick = b.world.tick
        c.poll(2.0)  # disarmed: the physics runs on, in real time, in lockstep too
        assert b.world.tick - tick == pytest.approx(2.0 / PERIOD_S, abs=2)
        assert at_rest_on_the_ground(c) and b.world.rotor_rad_s == pytest.approx((0.0,) * 4, abs=1e-3)
        s = b.summary()
        assert (s["arms"], s["disarms"], s["liftoffs"], s["touchdowns"]) == (cycle + 1,) * 4
    # One stream of samples from the first arm on: every stamp one period after the one before (none
    # skipped, none repeated: lockstep re-sends would repeat and there were no waits for answers).
    first = b.world.boot_ms
    stamps = [t for t in c.stamps if t >= first]
    assert stamps == list(range(first, first + PERIOD_MS * len(stamps), PERIOD_MS))
    kinds = [e["kind"] for e in b.summary()["events"] if e["kind"] in ("arm", "disarm", "touchdown", "liftoff")]
    assert kinds == ["arm", "liftoff", "disarm", "touchdown"] * 3
    assert b.summary()["ok"] and not b.done


def test_disarmed_motor_commands_are_ignored_and_counted_and_do_not_pace_the_physics():
    c, b = flown_and_disarmed(lockstep=True, seconds=0.5)
    tick = b.world.tick
    for _ in range(50):  # answers as fast as they come: in lockstep they would step the physics
        c.command(CLIMB)
    assert b.world.tick - tick <= 1 and b.summary()["commands_while_disarmed"] == 50
    assert b.cmd == (0.0, 0.0, 0.0, 0.0)


def test_rearmed_in_lockstep_the_board_waits_for_answers_again():
    c, b = flown_and_disarmed(lockstep=True, seconds=0.2)
    c.poll(1.0)
    c.arm()
    pending, tick = b.pending_ms, b.world.tick
    c.poll(0.09)  # less than the re-send period: nothing moves without an answer
    assert (b.pending_ms, b.world.tick) == (pending, tick)
    c.command(CLIMB)
    assert b.world.tick == tick + 1 and b.pending_ms == pending + PERIOD_MS


def test_the_real_time_command_watchdog_disarms_and_the_vehicle_comes_down_then_it_arms_again():
    c = started(lockstep=False)
    b = c.board
    c.arm()
    c.fly_real_time(1.0, CLIMB)
    c.poll(0.25)  # no commands: the 200 ms watchdog
    assert b.state is BoardState.IDLE and not b.done
    assert any("command watchdog" in t for t in c.statustexts)
    c.poll(2.0)
    assert at_rest_on_the_ground(c)
    c.arm()
    c.fly_real_time(1.0, CLIMB)
    assert b.armed and z(c) < -0.2
    assert b.summary()["ok"]


def test_the_lockstep_no_progress_rule_disarms_a_re_armable_board_instead_of_ending_the_run():
    c = started(lockstep=True)
    b = c.board
    c.arm()
    c.fly_lockstep(1.0, CLIMB)
    c.poll(2.1)
    assert b.state is BoardState.IDLE and not b.done
    assert any("no valid answer for 2 s" in t for t in c.statustexts)
    c.poll(2.0)
    assert at_rest_on_the_ground(c)


def test_a_quiet_companion_is_let_go_while_idle():
    c, b = flown_and_disarmed(lockstep=False, seconds=0.1)
    for _ in range(4000):  # 4 s of silence, not even heartbeats
        c.now += 0.001
        b.poll(c.now)
    assert not b.companion_seen and b.state is BoardState.IDLE


def test_an_airborne_scenario_still_ends_its_run_at_the_disarm():
    board = BoardCore(VEHICLE, load_scenario("hover"), True, 0.0)
    c = Companion(board)
    c.poll(0.01)
    c.arm()
    c.fly_lockstep(0.1, (VEHICLE.hover_omega_rad_s,) * 4)
    c.arm(False)
    assert board.done and board.summary()["reason"].startswith("disarmed by the companion")


def test_the_transition_table_is_the_one_place_that_says_what_follows_what():
    assert TRANSITIONS[(BoardState.ARMED, BoardEvent.DISARM)] is BoardState.IDLE
    assert TRANSITIONS[(BoardState.IDLE, BoardEvent.ARM)] is BoardState.ARMED
    # Nothing leaves FINISHED, and the frozen pre-arm state is never re-entered.
    assert not [k for k in TRANSITIONS if k[0] is BoardState.FINISHED]
    assert BoardState.DISARMED not in TRANSITIONS.values()
