"""The board side of the wire contract as a sans-I/O state machine: bytes and wall time in, bytes out.

It plays the flight-controller board and the navigation unit in front of the simulated ``World``. The
UDP server (``fcstack sitl``) and the serial board emulator (``fcstack board``) are thin adapters
around it. Rules (see PROTOCOL.md): before the arm it streams the scenario's initial state, frozen, and
ignores motor commands; physics starts at the arm (the first sample after the ACK is simulated time
0). Real time: one control period per wall period, the latest command held, 200 ms command watchdog.
Lockstep: a period is simulated only when the answer to the pending sample arrives; the pending sample
is sent again after 100 ms without one; 2 s without progress ends the run as a failure.

The heartbeat's ``custom_mode`` bit 0 says "lockstep", so the companion can pick the matching
watchdog rule without being told.

On a scenario with a ground the board is re-armable: a disarm (the companion's, or a watchdog's) stops the
rotors and leaves the physics running (the vehicle falls, lands and rests), and an arm flies again from
there, any number of times. While disarmed the physics advances one period per wall period, in lockstep
too (no motor commands come to pace it); touchdowns and lift-offs are events. Airborne scenarios keep
the single flight: the disarm ends the run.
"""

from __future__ import annotations

import copy
import enum
import math
from collections import deque
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.params import Scenario, Vehicle
from fcstack.core.taps import NO_TAP, BoardTap
from fcstack.core.types import MotorCommand, NavSample
from fcstack.core.wire import (
    ARM_PARAM1,
    BOARD,
    BOARD_AUTOPILOT,
    BOARD_MAV_TYPE,
    COMMAND_WATCHDOG_MS,
    COMMAND_WATCHDOG_S,
    COMPANION,
    CUSTOM_MODE_LOCKSTEP,
    DEFAULT_RPM_RATE_HZ,
    DISARM_PARAM1,
    HEARTBEAT_PERIOD_S,
    LOCKSTEP_NO_PROGRESS_S,
    LOCKSTEP_RESEND_S,
    MAV_CMD_COMPONENT_ARM_DISARM,
)
from fcstack.link.codec import MavlinkCodec
from fcstack.link.command import CommandRejection, validate_motor_command
from sitl.world import World

_RAD_S_TO_RPM = 30.0 / math.pi
EVENTS_KEPT = 200  # every record is bounded: a long or noisy run keeps the newest events and counts the rest
# A disarmed board lets its companion go after this long without a frame from it (three missed heartbeats),
# so a new companion can connect.
COMPANION_QUIET_S = 3.0 * HEARTBEAT_PERIOD_S


class BoardState(enum.Enum):
    DISARMED = "disarmed"  # before the first arm: streaming the frozen initial state, motor commands ignored
    ARMED = "armed"  # physics running, motor commands applied
    IDLE = "idle"  # disarmed after a flight (re-armable board): physics running in real time, rotors 0
    FINISHED = "finished"  # the run is over (disarmed, duration reached, watchdog, failure)


class BoardEvent(enum.Enum):
    ARM = "arm"  # an accepted arm command
    DISARM = "disarm"  # a disarm or a watchdog on a re-armable board
    FINISH = "finish"  # disarm (single flight), duration reached, watchdog, failure


# The board's one table of transitions; anything not listed is a bug.
TRANSITIONS: dict[tuple[BoardState, BoardEvent], BoardState] = {
    (BoardState.DISARMED, BoardEvent.ARM): BoardState.ARMED,
    (BoardState.DISARMED, BoardEvent.FINISH): BoardState.FINISHED,
    (BoardState.ARMED, BoardEvent.FINISH): BoardState.FINISHED,
    (BoardState.ARMED, BoardEvent.DISARM): BoardState.IDLE,
    (BoardState.IDLE, BoardEvent.ARM): BoardState.ARMED,
    (BoardState.IDLE, BoardEvent.FINISH): BoardState.FINISHED,
}


@dataclass
class BoardStats:
    samples_sent: int = 0
    resends: int = 0
    commands_applied: int = 0
    commands_rejected: dict = field(default_factory=dict)
    commands_stale: int = 0  # answers to a sample other than the pending one (lockstep) or older (real time)
    commands_disarmed: int = 0  # motor commands while disarmed (ignored)
    late_periods: int = 0  # real time: periods started more than one period late
    commands_misaddressed: int = 0  # COMMAND_LONG for another system or component (ignored)
    commands_bad_param: int = 0  # COMMAND_LONG with a non-finite or out-of-range parameter (denied)
    companions: int = 0  # companions that completed the handshake
    arms: int = 0  # accepted arms that armed the board
    disarms: int = 0  # disarms of a re-armable board (the companion's or a watchdog's); the run goes on
    touchdowns: int = 0
    liftoffs: int = 0
    events: deque = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))
    events_dropped: int = 0  # oldest events let go once EVENTS_KEPT were kept


class BoardCore:
    def __init__(
        self,
        vehicle: Vehicle,
        scenario: Scenario,
        lockstep: bool,
        now_s: float,
        duration_s: float | None = None,
        codec: MavlinkCodec | None = None,
        tap: BoardTap = NO_TAP,
    ):
        self.vehicle, self.scenario, self.lockstep = vehicle, scenario, lockstep
        self.codec = codec or MavlinkCodec(*BOARD, peer=COMPANION)
        self.world = World(vehicle, scenario)
        self.rearmable = scenario.ground is not None  # a disarm leaves the vehicle on the ground, not falling forever
        # The frozen pre-arm state, read from a copy: reading the sensor steps its noise, and the number
        # of pre-arm samples depends on wall time, which would make seeded lockstep runs differ.
        self.prearm_sample = NavSample(0, *copy.deepcopy(self.world.sensor).measure())
        self.duration_s = duration_s if duration_s is not None else scenario.duration_s
        self.period_s = 1.0 / scenario.control_hz
        self.period_ms = 1000 // scenario.control_hz
        self.rpm_every = max(1, scenario.control_hz // DEFAULT_RPM_RATE_HZ)
        self.omega_max = vehicle.omega_max_rad_s
        self.tap = tap
        self.boot_s = now_s
        self.outbox: list[bytes] = []
        self.stats = BoardStats()
        self.state = BoardState.DISARMED
        self.companion_seen = False
        self.last_heard_s = now_s
        self.failed = False
        self.reason = ""
        # Until the first command arrives the rotors hold the initial state's speeds (trim for airborne
        # starts), so a late first command does not drop the vehicle.
        self.cmd: tuple = self.world.rotor_rad_s
        self.next_tick_s = now_s
        self.next_hb_s = now_s
        self.last_cmd_s = now_s
        self.last_progress_s = now_s
        self.pending: bytes = b""
        self.pending_sample = None  # the NavSample in ``pending``: the sensor is read once per tick
        self.pending_ms = -1
        self.sent_pending_s = now_s

    answered = False  # the loop's latency probe: the board answers no sample

    @property
    def armed(self) -> bool:
        return self.state is BoardState.ARMED

    @property
    def done(self) -> bool:
        return self.state is BoardState.FINISHED

    def _go(self, event: BoardEvent) -> None:
        self.state = TRANSITIONS[(self.state, event)]

    # --- helpers ------------------------------------------------------------------------------------

    def _event(self, now_s: float, kind: str, text: str) -> None:
        if len(self.stats.events) == EVENTS_KEPT:
            self.stats.events_dropped += 1
        self.stats.events.append({"t_wall_s": round(now_s - self.boot_s, 6), "t_sim_s": self.world.t_s,
                                  "kind": kind, "text": text})
        self.tap.event(now_s, kind, text)

    def _send(self, data: bytes) -> None:
        self.outbox.append(data)

    def _heartbeat(self) -> bytes:
        base = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        return self.codec.heartbeat(BOARD_MAV_TYPE, BOARD_AUTOPILOT, base,
                                    CUSTOM_MODE_LOCKSTEP if self.lockstep else 0,
                                    mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY)

    def _sample_bytes(self, stamp_ms: int, s: NavSample) -> bytes:
        c = self.codec
        return (c.attitude_quaternion(stamp_ms, s.q_body_to_ned, s.omega_body_rad_s)
                + c.local_position_ned(stamp_ms, s.pos_ned_m, s.vel_ned_m_s))

    def _send_sample(self, now_s: float) -> None:
        stamp = self.world.time_boot_ms
        self.pending_sample = self.world.sample()
        self.pending = self._sample_bytes(stamp, self.pending_sample)
        self.pending_ms = stamp
        self.sent_pending_s = now_s
        self._send(self.pending)
        self.stats.samples_sent += 1
        if self.world.tick % self.rpm_every == 0:
            # The four in one datagram, after the sample's: the peer reads them while the answer is on its way.
            rpm = self.codec.raw_rpm
            self._send(b"".join([rpm(i, omega * _RAD_S_TO_RPM) for i, omega in enumerate(self.world.rotor_rad_s)]))

    def _record_truth(self, now_s: float) -> None:
        w = self.world
        self.tap.truth(now_s, w.time_boot_ms, w.t_s, w.state)

    def finish(self, now_s: float, failed: bool, reason: str) -> None:
        if self.done:
            return
        was_armed = self.armed
        self._go(BoardEvent.FINISH)
        self.failed, self.reason = failed, reason
        if was_armed:
            self._send(self._heartbeat())
        self._event(now_s, "error" if failed else "info", reason)

    def _stamp_now(self, now_s: float) -> int:
        return int((now_s - self.boot_s) * 1000.0) // self.period_ms * self.period_ms

    # --- inputs -------------------------------------------------------------------------------------

    @property
    def peer_ok(self) -> bool:
        return self.companion_seen

    def after_send(self) -> None:
        """Nothing waits for the answer to go out on the board side (``fcstack.runtime.loop.Machine``)."""

    def receive(self, data: bytes, now_s: float) -> None:
        for msg in self.codec.feed(data):
            self.last_heard_s = now_s  # every delivered frame passed the codec's source (and signature) checks
            mid = type(msg).id  # not msg.id: STATUSTEXT, RAW_IMU... have a field named id
            if mid == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
                self._on_command(msg, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
                self._on_command_long(msg, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT and not self.companion_seen:
                # Over udpin nothing can be sent before the companion's first datagram: answer it at
                # once rather than at the next 1 Hz heartbeat.
                self.companion_seen = True
                self.stats.companions += 1
                if self.stats.companions > 1:
                    self._event(now_s, "info", "a new companion connected")
                self._send(self._heartbeat())

    def _on_command_long(self, msg, now_s: float) -> None:
        if (msg.target_system, msg.target_component) != (self.codec.sysid, self.codec.compid):
            self.stats.commands_misaddressed += 1
            return
        if msg.command != MAV_CMD_COMPONENT_ARM_DISARM:
            self._send(self.codec.command_ack(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, *COMPANION))
            return
        if msg.param1 not in (ARM_PARAM1, DISARM_PARAM1):
            self.stats.commands_bad_param += 1
            self._send(self.codec.command_ack(msg.command, mavlink.MAV_RESULT_DENIED, *COMPANION))
            return
        arm = msg.param1 == ARM_PARAM1
        self._send(self.codec.command_ack(msg.command, mavlink.MAV_RESULT_ACCEPTED, *COMPANION))
        if arm and self.state is BoardState.IDLE:
            self._go(BoardEvent.ARM)
            self.stats.arms += 1
            self._send(self._heartbeat())
            self._event(now_s, "arm", f"armed again at t = {self.world.t_s:.3f} s")
            self.last_cmd_s = self.last_progress_s = now_s
            if self.lockstep:  # one period more (rotors at 0 until the first command): a new sample to answer
                self._step_lockstep(now_s)
        elif arm and self.state is BoardState.DISARMED:
            self._go(BoardEvent.ARM)
            self.stats.arms += 1
            # Sim time 0 gets the next stamp after every pre-arm sample already sent.
            self.world.boot_ms = max(self._stamp_now(now_s), self.pending_ms + self.period_ms)
            self._send(self._heartbeat())
            self._event(now_s, "arm", "armed: physics starts")
            self.last_cmd_s = self.last_progress_s = now_s
            self.next_tick_s = now_s + self.period_s
            self._record_truth(now_s)
            self._send_sample(now_s)
        elif not arm and self.armed:
            text = f"disarmed by the companion at t = {self.world.t_s:.3f} s"
            if self.rearmable:
                self._disarm(now_s, "disarm", text)
            else:
                self.finish(now_s, False, text)

    def _disarm(self, now_s: float, kind: str, text: str) -> None:
        """Rotors to 0, physics on (in real time from now): the vehicle comes down and rests."""
        self._go(BoardEvent.DISARM)
        self.stats.disarms += 1
        self.cmd = (0.0, 0.0, 0.0, 0.0)
        self._send(self._heartbeat())
        self._event(now_s, kind, text)
        if self.lockstep:
            self.next_tick_s = now_s + self.period_s

    def _on_command(self, msg, now_s: float) -> None:
        if not self.armed:
            self.stats.commands_disarmed += 1
            return
        cmd = validate_motor_command(msg, self.omega_max)
        if isinstance(cmd, CommandRejection):
            key = cmd.value
            self.stats.commands_rejected[key] = self.stats.commands_rejected.get(key, 0) + 1
            if self.stats.commands_rejected[key] == 1:
                self._event(now_s, "rejected", f"motor command rejected: {key}")
            return
        assert isinstance(cmd, MotorCommand)
        if self.lockstep:
            if cmd.time_boot_ms != self.pending_ms:
                self.stats.commands_stale += 1
                return
            self._apply(cmd, now_s)
            self._step_lockstep(now_s)
        else:
            if cmd.time_boot_ms > self.pending_ms:  # answers a sample never sent
                self.stats.commands_stale += 1
                return
            self._apply(cmd, now_s)

    def _apply(self, cmd: MotorCommand, now_s: float) -> None:
        self.cmd = cmd.omega_rad_s
        self.last_cmd_s = now_s
        self.stats.commands_applied += 1
        self.tap.applied(now_s, cmd.time_boot_ms, cmd.omega_rad_s)

    def _advance(self, now_s: float) -> None:
        w = self.world
        w.advance(self.cmd)
        self._record_truth(now_s)
        if w.contact_events:
            for c in w.contact_events:
                e = c.event
                if e.kind == "touchdown":
                    self.stats.touchdowns += 1
                    text = (f"touchdown at t = {c.t_s:.3f} s: {e.speed_down_m_s:.2f} m/s down, "
                            f"{e.speed_horizontal_m_s:.2f} m/s across")
                else:
                    self.stats.liftoffs += 1
                    text = f"lift-off at t = {c.t_s:.3f} s"
                self._event(now_s, e.kind, text)
            w.contact_events.clear()

    def _step_lockstep(self, now_s: float) -> None:
        self._advance(now_s)
        self.last_progress_s = now_s
        if not self.world.finite():
            self.finish(now_s, True, "the simulated state is no longer finite")
        elif self.world.t_s > self.duration_s + 1e-9:
            self.finish(now_s, False, f"duration {self.duration_s:g} s reached")
        else:
            self._send_sample(now_s)

    # --- time ---------------------------------------------------------------------------------------

    def poll(self, now_s: float) -> float:
        """Do what is due at ``now_s``; return the wall time of the next thing due."""
        if self.done:
            return now_s
        if now_s >= self.next_hb_s:
            self._send(self._heartbeat())
            self.next_hb_s += HEARTBEAT_PERIOD_S * max(1, math.floor((now_s - self.next_hb_s) / HEARTBEAT_PERIOD_S) + 1)
        if not self.armed and self.companion_seen and now_s - self.last_heard_s >= COMPANION_QUIET_S:
            self.companion_seen = False
            self._event(now_s, "info", f"companion quiet for {COMPANION_QUIET_S:g} s while disarmed: "
                                       "accepting a new one")
        if self.state is BoardState.DISARMED:
            if now_s >= self.next_tick_s:  # frozen initial state, stamped by the wall clock
                self._send(self._sample_bytes(self._stamp_now(now_s), self.prearm_sample))
                self.pending_ms = self._stamp_now(now_s)
                self.next_tick_s += self.period_s * max(1, math.floor((now_s - self.next_tick_s) / self.period_s) + 1)
            return min(self.next_hb_s, self.next_tick_s)
        if self.armed and self.lockstep:
            if now_s - self.last_progress_s >= LOCKSTEP_NO_PROGRESS_S:
                if self.rearmable:
                    self._send(self.codec.statustext("lockstep: no valid answer for 2 s: motors stopped, disarmed",
                                                     mavlink.MAV_SEVERITY_CRITICAL))
                    self._disarm(now_s, "watchdog", "lockstep: no valid answer for 2 s: motors 0, disarmed")
                    return now_s
                self.finish(now_s, True, "lockstep: no valid answer for 2 s: run ended")
                return now_s
            if now_s - self.sent_pending_s >= LOCKSTEP_RESEND_S:
                # Framed anew, not the same bytes: a signed copy would be dropped as a replay, and a
                # repeated sequence number reads as 254 lost frames.
                self.pending = self._sample_bytes(self.pending_ms, self.pending_sample)
                self._send(self.pending)
                self.sent_pending_s = now_s
                self.stats.resends += 1
            return min(self.next_hb_s, self.sent_pending_s + LOCKSTEP_RESEND_S,
                       self.last_progress_s + LOCKSTEP_NO_PROGRESS_S)
        if self.armed and now_s - self.last_cmd_s >= COMMAND_WATCHDOG_S:
            self.cmd = (0.0, 0.0, 0.0, 0.0)
            self._send(self.codec.statustext(f"command watchdog: no motor command for {COMMAND_WATCHDOG_MS} ms, motors stopped",
                                             mavlink.MAV_SEVERITY_CRITICAL))
            text = f"command watchdog after {now_s - self.last_cmd_s:.3f} s: motors 0, disarmed"
            if self.rearmable:
                self._disarm(now_s, "watchdog", text)
                return now_s
            self._event(now_s, "watchdog", text)
            self.finish(now_s, True, "command watchdog: motors stopped and disarmed")
            return now_s
        if now_s >= self.next_tick_s:
            late = now_s - self.next_tick_s
            if late > self.period_s:
                self.stats.late_periods += 1
            self._advance(now_s)
            self.next_tick_s += self.period_s
            if not self.world.finite():
                self.finish(now_s, True, "the simulated state is no longer finite")
                return now_s
            if self.world.t_s > self.duration_s + 1e-9:
                self.finish(now_s, False, f"duration {self.duration_s:g} s reached")
                return now_s
            self._send_sample(now_s)
        if not self.armed:  # idle: the real-time ticks alone (lockstep too: no answers come to pace it)
            return min(self.next_hb_s, self.next_tick_s)
        return min(self.next_hb_s, self.next_tick_s, self.last_cmd_s + COMMAND_WATCHDOG_S)

    # --- results ------------------------------------------------------------------------------------

    def summary(self) -> dict:
        s = self.stats
        out = {
            "mode": "lockstep" if self.lockstep else "real time",
            "scenario": self.scenario.name,
            "sim_time_s": self.world.t_s,
            "ok": not self.failed,
            "reason": self.reason,
            "samples_sent": s.samples_sent,
            "resends": s.resends,
            "commands_applied": s.commands_applied,
            "commands_rejected": dict(s.commands_rejected),
            "commands_stale": s.commands_stale,
            "commands_while_disarmed": s.commands_disarmed,
            "late_periods": s.late_periods,
            "link": self.codec.counters.as_dict(),
            "commands_misaddressed": s.commands_misaddressed,
            "commands_bad_param": s.commands_bad_param,
            "companions": s.companions,
            "arms": s.arms,
            "disarms": s.disarms,
            "touchdowns": s.touchdowns,
            "liftoffs": s.liftoffs,
            "on_ground": self.world.on_ground,
            "events": list(s.events),
            "events_dropped": s.events_dropped,
        }
        return out
