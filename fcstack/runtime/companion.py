"""The companion side of the wire contract as a sans-I/O state machine: bytes and wall time in, bytes out.

waiting (heartbeats, until the board's heartbeat) -> arming (COMMAND_LONG arm, repeated until the ACK)
-> flying (each complete navigation sample after the ACK is answered at once with
ACTUATOR_OUTPUT_STATUS; simulated time 0 is the first of them) -> disarming -> done.

The controller is called as ``controller.step(nav, reference(t), t)``; everything about links, clocks
and watchdogs stays here. With an ``autopilot`` (``fcstack.vehicle.autopilot.Autopilot``) the reference
is the autopilot's, the board is armed and disarmed as the autopilot wants, and gain changes it
accepted are applied between two steps. With a scripted trajectory it starts the autopilot in its
scripted mode and flies exactly as without one, until a ground station takes over; without one the
companion waits disarmed (idle) for the operator, flies when armed, and is idle again after each disarm. Navigation watchdog: no complete sample for 100 ms while armed (2 s in
lockstep, which the board announces in its heartbeat) -> stop commanding, send disarm, fail.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.controller import Controller
from fcstack.core.params import DEFAULT_NAV_LIMITS, NavLimits
from fcstack.core.taps import NO_TAP, FlightTap
from fcstack.core.types import NavSample, Reference
from fcstack.core.wire import (
    BOARD,
    COMPANION,
    COMPANION_AUTOPILOT,
    COMPANION_MAV_TYPE,
    CUSTOM_MODE_LOCKSTEP,
    HEARTBEAT_PERIOD_S,
    LOCKSTEP_NO_PROGRESS_S,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_MODE_FLAG_SAFETY_ARMED,
    NAV_WATCHDOG_S,
)
from fcstack.link.codec import MavlinkCodec
from fcstack.link.nav import NavAssembler, Repeat
from fcstack.vehicle.autopilot import Autopilot
from fcstack.vehicle.modes import Mode

ARM_RETRY_S = 0.1  # well inside the board's 200 ms command watchdog, should an ACK be lost
ARM_TIMEOUT_S = 5.0
# After the disarm, wait this long for the board to confirm, sending it again every DISARM_RESEND_S (on a
# noisy line one copy in twenty can be lost), then end: a board that is gone cannot answer, and its own
# watchdog stops the motors anyway. While the board is still heard (a sample within BOARD_HEARD_S: in
# lockstep it sends its pending sample again every 0.1 s) the wait goes on, up to DISARM_WAIT_HEARD_S.
DISARM_WAIT_S = NAV_WATCHDOG_S
DISARM_RESEND_S = NAV_WATCHDOG_S / 2
BOARD_HEARD_S = 1.5 * NAV_WATCHDOG_S
DISARM_WAIT_HEARD_S = 1.0
# Lockstep, the flight's last command sent: the disarm waits until the board's next sample shows that
# command applied (a lost one is asked for again by the board's 0.1 s re-send, and answered), at most
# five of those re-sends; then it goes anyway. A disarm sent at once would overtake a lost last command.
FINAL_CONFIRM_S = 0.5
EVENTS_KEPT = 200  # every record is bounded: the newest kept, the rest counted
STATUSTEXT_KEPT = 20
# The board's clock against ours: the least-delayed sample gives the offset; the estimate may rise this fast
# (s per s) to follow clock drift, and a stamp may lead it by the slack before it is refused as "future".
CLOCK_DRIFT_ALLOWANCE = 1e-3
STAMP_SLACK_MS = 10
IDLE_RAD_S = (0.0, 0.0, 0.0, 0.0)  # rotors while armed on the ground, before the takeoff
BOARD_HEARTBEAT_LOST_S = 3.0  # the board's heartbeat is 1 Hz: three missed is a board the pre-arm check refuses


class FlightState(enum.Enum):
    WAITING = "waiting"  # heartbeats out, until the board's heartbeat
    IDLE = "idle"  # board seen, disarmed: waiting for the operator to arm (no scripted trajectory)
    ARMING = "arming"  # arm command repeated until the ACK (or an armed heartbeat)
    FLYING = "flying"  # every complete sample answered with a motor command
    DISARMING = "disarming"  # disarm sent, waiting for the board to confirm
    DONE = "done"


class FlightEvent(enum.Enum):
    BOARD_SEEN = "board_seen"
    STANDBY = "standby"  # board seen, nothing scripted: wait for the operator
    ARM_REQUEST = "arm_request"  # the autopilot wants the board armed
    REST = "rest"  # disarmed (or the arm refused) with an operator in charge: idle again
    ARMED = "armed"  # ACK accepted, or the board's heartbeat says armed
    STOP = "stop"  # flight complete, navigation lost, refused, timed out, aborted: disarm
    DISARMED = "disarmed"  # the board confirmed, or the wait for it ran out
    BOARD_DISARMED = "board_disarmed"  # the board disarmed by itself during the flight
    FAIL = "fail"  # nothing more can be sent


S, E = FlightState, FlightEvent
# The companion's one table of transitions; anything not listed is a bug.
TRANSITIONS: dict[tuple[FlightState, FlightEvent], FlightState] = {
    (S.WAITING, E.BOARD_SEEN): S.ARMING,
    (S.WAITING, E.STOP): S.DONE,
    (S.WAITING, E.STANDBY): S.IDLE,
    (S.IDLE, E.ARM_REQUEST): S.ARMING,
    (S.IDLE, E.STOP): S.DONE,
    (S.ARMING, E.REST): S.IDLE,
    (S.FLYING, E.REST): S.IDLE,
    (S.DISARMING, E.REST): S.IDLE,
    (S.ARMING, E.ARMED): S.FLYING,
    (S.ARMING, E.STOP): S.DISARMING,
    (S.FLYING, E.STOP): S.DISARMING,
    (S.FLYING, E.BOARD_DISARMED): S.DONE,
    (S.DISARMING, E.DISARMED): S.DONE,
    **{(state, E.FAIL): S.DONE for state in FlightState},
}
del S, E


@dataclass
class FlightStats:
    samples: int = 0
    repeats_answered: int = 0
    commands_sent: int = 0
    commands_suppressed: int = 0  # non-finite or out-of-range outputs never sent
    pre_arm_samples: int = 0
    statustext_received: int = 0
    events_dropped: int = 0
    board_rpm: list = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    pos_err_sq: float = 0.0
    pos_err_max: float = 0.0
    vel_err_sq: float = 0.0
    events: deque = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))
    statustext: deque = field(default_factory=lambda: deque(maxlen=STATUSTEXT_KEPT))


class Companion:
    def __init__(
        self,
        controller: Controller,
        reference: Callable[[float], Reference],
        duration_s: float,
        now_s: float,
        omega_max_rad_s: float,
        codec: MavlinkCodec | None = None,
        lockstep: bool | None = None,
        tap: FlightTap = NO_TAP,
        nav_limits: NavLimits = DEFAULT_NAV_LIMITS,
        autopilot: Autopilot | None = None,
    ):
        self.controller, self.reference, self.duration_s = controller, reference, duration_s
        self.omega_max = omega_max_rad_s
        self.codec = codec or MavlinkCodec(*COMPANION, peer=BOARD)
        self.nav = NavAssembler(nav_limits)
        self.lockstep_forced = lockstep
        self.lockstep = bool(lockstep)
        self.tap = tap
        self.start_s = now_s
        self.state = FlightState.WAITING
        self.outbox: list[bytes] = []
        self.stats = FlightStats()
        self.exit_code = 0
        self.reason = ""
        self.next_hb_s = now_s
        self.next_arm_s = now_s
        self.last_nav_s = now_s
        self.t0_ms: int | None = None
        self.last_answer: bytes = b""
        self.last_answer_ms = -1
        self.answered = False  # set when receive() answered a sample: the loop measures latency on it
        self._step_record: tuple | None = None  # the last step, for the tap once its answer is out
        # A scripted reference is a function of time alone: the next period's is worked out while the
        # board takes its turn, (stamp ms, reference), so the next sample's step does not wait for it.
        self._ref_ahead: tuple | None = None
        self.board_seen = False
        self.arm_start_s = now_s
        self.last_sample_s = now_s
        self.period_ms = max(1, round(controller.dt * 1000))
        self.pre_arm_last: NavSample | None = None
        self.disarm_began_s = 0.0
        self.disarm_resend_s = 0.0
        self._final_ms: int | None = None  # lockstep: the last command's stamp, until the board shows it applied
        self._clock_offset_ms: float | None = None  # least (arrival - stamp) seen, rising slowly
        self._offset_at_s = now_s
        self.autopilot = autopilot
        # An operator flies it (no scripted trajectory): idle between flights, each flight from t = 0.
        self.operator = autopilot is not None and autopilot.scripted is None
        self.board_hb_s = -math.inf
        self.flights = 0
        if autopilot is not None:
            autopilot.rotor_rpm = self.stats.board_rpm

    @property
    def done(self) -> bool:
        return self.state is FlightState.DONE

    @property
    def peer_ok(self) -> bool:
        return self.board_seen

    def _go(self, event: FlightEvent) -> None:
        self.state = TRANSITIONS[(self.state, event)]

    def _event(self, now_s: float, kind: str, text: str) -> None:
        if len(self.stats.events) == EVENTS_KEPT:
            self.stats.events_dropped += 1
        self.stats.events.append({"t_wall_s": round(now_s - self.start_s, 6), "kind": kind, "text": text})
        self.tap.event(now_s, kind, text)

    def _heartbeat(self) -> bytes:
        return self.codec.heartbeat(COMPANION_MAV_TYPE, COMPANION_AUTOPILOT)

    def _begin_disarm(self, now_s: float, exit_code: int, reason: str, after_last_command: bool = False) -> None:
        """``after_last_command``: the flight is complete and its last command was just sent; in lockstep
        the disarm then waits for that command to be applied (``FINAL_CONFIRM_S``)."""
        if self.state in (FlightState.DISARMING, FlightState.DONE):
            return
        self.exit_code, self.reason = exit_code, reason
        self._event(now_s, "error" if exit_code else "info", reason)
        if self.autopilot is not None:
            self.autopilot.board_disarmed(now_s, reason)
        if self.state is FlightState.IDLE:
            self._go(FlightEvent.STOP)
            return
        if after_last_command and self.lockstep and self.state is FlightState.FLYING:
            self._final_ms = self.last_answer_ms
            self.disarm_began_s = now_s
        elif self.state in (FlightState.FLYING, FlightState.ARMING):
            self._send_disarm(now_s)
        self._go(FlightEvent.STOP)

    def _send_disarm(self, now_s: float) -> None:
        self._final_ms = None
        self.outbox.append(self.codec.command_long_arm(False, *BOARD))
        self.disarm_began_s = now_s
        self.disarm_resend_s = now_s + DISARM_RESEND_S

    def _confirm_last_command(self, s: NavSample | Repeat, now_s: float) -> None:
        """Disarming in lockstep before the last command is known applied: a re-send of the last sample
        is answered again; the next sample shows the command applied, and the disarm goes."""
        if isinstance(s, Repeat):
            self._answer_again(s)
        elif s.time_boot_ms > self._final_ms:
            self._send_disarm(now_s)

    def _answer_again(self, s: Repeat) -> bool:
        """A re-send of the last answered sample (its answer was lost): the same answer again."""
        if s.time_boot_ms != self.last_answer_ms or not self.last_answer:
            return False
        self.outbox.append(self.last_answer)
        self.stats.repeats_answered += 1
        self.answered = True
        return True

    def fail(self, now_s: float, reason: str) -> None:
        """End at once with a failure (nothing more can be sent: no board, or the link is gone)."""
        self.exit_code, self.reason = 1, reason
        self._event(now_s, "error", reason)
        self._go(FlightEvent.FAIL)

    def abort(self, now_s: float, reason: str) -> None:
        """Stop from outside (a signal, a closed link): disarm if armed, exit non-zero. An operator's session
        stopped while idle (disarmed, between flights) ends normally."""
        if self._final_ms is not None and self.state is FlightState.DISARMING:
            self._send_disarm(now_s)  # no more waiting for the last command to show as applied
        self._begin_disarm(now_s, 0 if self.state is FlightState.IDLE else 1, reason)

    # --- inputs -------------------------------------------------------------------------------------

    def after_send(self) -> None:
        """Hand the last step to the tap (the flight log, the status line). The loop calls this once the
        answer is sent, so recording a step is never on the way from a sample to its command; the
        controller's telemetry is still the step's, since the next step records this one first."""
        record = self._step_record
        if record is not None:
            self._step_record = None
            self.tap.step(*record)
            ap = self.autopilot
            if self.t0_ms is not None and (ap is None or ap.mode is Mode.SCRIPTED):
                ms = record[1].time_boot_ms + self.period_ms
                t = (ms - self.t0_ms) / 1000.0
                if t <= self.duration_s + 1e-9:
                    self._ref_ahead = (ms, (self.reference if ap is None else ap.scripted)(t))

    def receive(self, data: bytes, now_s: float) -> None:
        self.answered = False
        if self.codec.datagrams:
            self.nav.new_datagram()
        for msg in self.codec.feed(data):
            mid = type(msg).id  # not msg.id: STATUSTEXT, RAW_IMU... have a field named id
            if mid == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION or mid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                got = self.nav.push(msg, self._max_stamp_ms(now_s))
                if got is not None:
                    self.last_sample_s = now_s
                    if isinstance(got, NavSample):
                        self._track_clock(now_s, got.time_boot_ms)
                    self._on_sample(got, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                self._on_heartbeat(msg, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_ACK:
                self._on_ack(msg, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_RAW_RPM:
                if 0 <= msg.index < 4 and math.isfinite(msg.frequency):
                    self.stats.board_rpm[msg.index] = msg.frequency
                    self.tap.rpm(now_s, msg.index, msg.frequency)
            elif mid == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
                text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
                self.stats.statustext.append(text)
                self.stats.statustext_received += 1
                self._event(now_s, "info", f"board: {text}")

    def _on_heartbeat(self, msg, now_s: float) -> None:
        self.board_hb_s = now_s
        if not self.board_seen:
            self.board_seen = True
            self._event(now_s, "info", "board heartbeat seen")
        if self.lockstep_forced is None:
            self.lockstep = bool(msg.custom_mode & CUSTOM_MODE_LOCKSTEP)
        if msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED:
            if self.state is FlightState.ARMING:  # the ACK was lost, but the board says it is armed
                self._armed(now_s, "armed (from the board's heartbeat)")
        else:
            if self.state is FlightState.FLYING:
                self._event(now_s, "disarm", "the board reports it is disarmed")
                said = (f": {self.stats.statustext[-1]}" if self.stats.statustext
                        else " (its own run may be shorter than this flight's duration)")
                if self.autopilot is not None:
                    self.autopilot.board_disarmed(now_s, f"the board disarmed during the flight{said}")
                if self.operator:
                    self._go(FlightEvent.REST)
                    return
                self.exit_code, self.reason = 1, f"the board disarmed during the flight{said}"
                self._go(FlightEvent.BOARD_DISARMED)
            elif self.state is FlightState.DISARMING:
                if self._final_ms is not None:  # the board ended its run at the flight's end: disarm all the same
                    self._send_disarm(now_s)
                self._event(now_s, "disarm", "disarmed")
                self._disarmed()

    def _on_ack(self, msg, now_s: float) -> None:
        if msg.command != MAV_CMD_COMPONENT_ARM_DISARM:
            return
        if self.state is FlightState.ARMING:
            if msg.result == mavlink.MAV_RESULT_ACCEPTED:
                self._armed(now_s, "armed")
            elif self.operator:
                self._event(now_s, "error", f"the board refused to arm (MAV_RESULT {msg.result})")
                self.autopilot.board_disarmed(now_s, f"the board refused to arm (MAV_RESULT {msg.result})")
                self._go(FlightEvent.REST)
            else:
                self._begin_disarm(now_s, 1, f"the board refused to arm (MAV_RESULT {msg.result})")
        elif self.state is FlightState.DISARMING:
            self._event(now_s, "disarm", "disarmed")
            self._disarmed()

    def _disarmed(self) -> None:
        self._go(FlightEvent.REST if self.operator else FlightEvent.DISARMED)

    def _track_clock(self, now_s: float, stamp_ms: int) -> None:
        """The board clock's offset from ours, from the least-delayed samples: a late sample cannot raise
        it, so a board catching up after a late one never looks ahead of its time."""
        observed = now_s * 1000.0 - stamp_ms
        est = self._clock_offset_ms
        if est is not None:
            est += CLOCK_DRIFT_ALLOWANCE * 1000.0 * (now_s - self._offset_at_s)
        self._clock_offset_ms = observed if est is None or observed < est else est
        self._offset_at_s = now_s

    def _max_stamp_ms(self, now_s: float) -> int | None:
        """The latest plausible stamp; a corrupted or forged stamp beyond it is refused.

        Lockstep in flight: the board advances one period per answer, so exactly one period past the last
        sample. Otherwise the board's clock now (our clock less its least-delay offset) plus two periods
        and a slack."""
        last = self.nav.last_time_boot_ms
        if last is None or self._clock_offset_ms is None:
            return None
        if self.lockstep and self.t0_ms is not None:
            return last + self.period_ms
        est = self._clock_offset_ms + CLOCK_DRIFT_ALLOWANCE * 1000.0 * (now_s - self._offset_at_s)
        return max(last, int(now_s * 1000.0 - est)) + 2 * self.period_ms + STAMP_SLACK_MS

    def _armed(self, now_s: float, text: str) -> None:
        self._go(FlightEvent.ARMED)
        self.last_nav_s = now_s
        self._event(now_s, "arm", text)
        ap = self.autopilot
        if ap is not None and ap.scripted is not None and self.flights == 0:
            ap.start_scripted(now_s)
        self.flights += 1

    def _on_sample(self, s: NavSample | Repeat, now_s: float) -> None:
        ap = self.autopilot
        if self._final_ms is not None and self.state is FlightState.DISARMING:
            self._confirm_last_command(s, now_s)
            return
        if self.state is not FlightState.FLYING:
            self.stats.pre_arm_samples += 1
            if isinstance(s, NavSample):
                self.pre_arm_last = s
                if ap is not None:
                    ap.observe(s, now_s)
                    if ap.pending_gains is not None:
                        self._apply_gains(s.time_boot_ms, now_s, False)
            return
        if isinstance(s, Repeat):
            if self._answer_again(s):
                return
            held = self.pre_arm_last
            if self.t0_ms is not None or held is None or held.time_boot_ms != s.time_boot_ms:
                return
            # Lockstep re-sent the first sample after the arm, which arrived before we knew we were armed.
            s = held
        self.last_nav_s = now_s
        if self.t0_ms is None:
            self.t0_ms = s.time_boot_ms
            if self.operator:  # each operator flight starts afresh; the log marks it for the replay
                self.controller.reset()
                self._apply_gains(s.time_boot_ms, now_s, True)
        t = (s.time_boot_ms - self.t0_ms) / 1000.0
        self.after_send()  # a step not yet recorded is recorded before the next one moves on
        if ap is None:
            if t > self.duration_s + 1e-9:
                self._begin_disarm(now_s, 0, f"flight of {self.duration_s:g} s complete")
                return
            ref = self._reference_ahead(s.time_boot_ms)
            if ref is None:
                ref = self.reference(t)
        else:
            if ap.pending_gains is not None:
                self._apply_gains(s.time_boot_ms, now_s, False)
            if ap.mode is Mode.SCRIPTED and t > self.duration_s + 1e-9:
                ap.scripted_done(now_s)
                self._begin_disarm(now_s, 0, f"flight of {self.duration_s:g} s complete")
                return
            if not ap.want_armed:
                if ap.events:
                    self._autopilot_events(ap, now_s)
                self._begin_disarm(now_s, 0, "disarmed by the autopilot")
                return
            ref = ap.reference(s, t, now_s, self._reference_ahead(s.time_boot_ms))
            if ap.events:
                self._autopilot_events(ap, now_s)
            if ap.mode is Mode.GROUND:  # armed on the ground: rotors idle until the takeoff, no controller step
                self._send(s.time_boot_ms, IDLE_RAD_S)
                return
        cmd = self.controller.step(s, ref, t)
        st = self.stats
        st.samples += 1
        if ref.euler_rad is None:
            pe = math.dist(s.pos_ned_m, ref.pos_ned_m)
            st.pos_err_sq += pe * pe
            st.pos_err_max = max(st.pos_err_max, pe)
            ve = math.dist(s.vel_ned_m_s, ref.vel_ned_m_s)
            st.vel_err_sq += ve * ve
        self._step_record = (now_s, s, ref, t, cmd)
        om = self.omega_max
        if not all(math.isfinite(w) and 0.0 <= w <= om for w in cmd):
            st.commands_suppressed += 1
            if st.commands_suppressed == 1:
                self._event(now_s, "error", f"controller output {cmd} out of range: not sent")
            return
        self._send(s.time_boot_ms, cmd)
        if t >= self.duration_s - 1e-9 and (ap is None or ap.mode is Mode.SCRIPTED):
            if ap is not None:
                ap.scripted_done(now_s)
            self._begin_disarm(now_s, 0, f"flight of {self.duration_s:g} s complete", after_last_command=True)

    def _reference_ahead(self, stamp_ms: int) -> Reference | None:
        """The scripted reference worked out ahead for this stamp, if it was (see ``after_send``)."""
        ahead = self._ref_ahead
        return ahead[1] if ahead is not None and ahead[0] == stamp_ms else None

    def _send(self, stamp_ms: int, cmd) -> None:
        out = self.codec.actuator_output_status(stamp_ms, cmd)
        self.outbox.append(out)
        self.last_answer, self.last_answer_ms = out, stamp_ms
        self.stats.commands_sent += 1
        self.answered = True

    def _apply_gains(self, stamp_ms: int, now_s: float, reset: bool) -> None:
        """Gain changes the autopilot accepted, before the step of the sample stamped ``stamp_ms`` (and
        the controller's reset at an operator flight's first step), into the controller and the log."""
        ap = self.autopilot
        if ap.events:
            self._autopilot_events(ap, now_s)
        taken = ap.take_gains()
        changes: dict = {}
        if taken is not None:
            gains, changes = taken
            self.controller.set_gains(gains)
            self._event(now_s, "info", "gains changed: " + ", ".join(f"{k} = {v:g}" for k, v in changes.items()))
        if taken is not None or reset:
            self.tap.gains(now_s, stamp_ms, self.controller.gains, changes, reset)

    # --- time ---------------------------------------------------------------------------------------

    def poll(self, now_s: float) -> float:
        if self.done:
            return now_s
        if now_s >= self.next_hb_s:
            self.outbox.append(self._heartbeat())
            self.next_hb_s = now_s + HEARTBEAT_PERIOD_S
        ap = self.autopilot
        if ap is not None:
            self._autopilot_poll(ap, now_s)
        if self.state is FlightState.WAITING and self.board_seen:
            self._go(FlightEvent.STANDBY if self.operator else FlightEvent.BOARD_SEEN)
            self.next_arm_s = self.arm_start_s = now_s
        if self.state is FlightState.IDLE:
            if not ap.want_armed:
                return self.next_hb_s
            self._go(FlightEvent.ARM_REQUEST)
            self.next_arm_s = self.arm_start_s = now_s
            self.t0_ms, self.last_answer, self.last_answer_ms = None, b"", -1
        if self.state is FlightState.ARMING and self.operator and not ap.want_armed:
            self._begin_disarm(now_s, 0, "arm cancelled by the autopilot")
        if self.state is FlightState.ARMING and now_s - self.arm_start_s > ARM_TIMEOUT_S:
            self._begin_disarm(now_s, 1, f"the board did not acknowledge the arm command within {ARM_TIMEOUT_S:g} s")
            return now_s
        if self.state is FlightState.ARMING and now_s >= self.next_arm_s:
            self.outbox.append(self.codec.command_long_arm(True, *BOARD))
            self.next_arm_s = now_s + ARM_RETRY_S
        if self.state is FlightState.FLYING:
            limit = LOCKSTEP_NO_PROGRESS_S if self.lockstep else NAV_WATCHDOG_S
            if now_s - self.last_nav_s >= limit:
                self._begin_disarm(now_s, 1, f"navigation lost: no complete sample for {now_s - self.last_nav_s:.3f} s"
                                   f" (limit {limit:g} s); motor commands stopped, disarm sent")
                return now_s
            return min(self.next_hb_s, self.last_nav_s + limit)
        if self.state is FlightState.DISARMING:
            waited = now_s - self.disarm_began_s
            if self._final_ms is not None:
                if waited < FINAL_CONFIRM_S:
                    return min(self.next_hb_s, self.disarm_began_s + FINAL_CONFIRM_S)
                self._send_disarm(now_s)  # the last command never showed as applied: disarm anyway
                return now_s
            heard = now_s - self.last_sample_s < BOARD_HEARD_S
            if waited >= DISARM_WAIT_HEARD_S or (waited >= DISARM_WAIT_S and not heard):
                self._event(now_s, "disarm", "no confirmation from the board: ending (its watchdog stops the motors)")
                self._go(FlightEvent.DISARMED)
                return now_s
            if now_s >= self.disarm_resend_s:
                self.outbox.append(self.codec.command_long_arm(False, *BOARD))
                self.disarm_resend_s = now_s + DISARM_RESEND_S
            return min(self.next_hb_s, self.disarm_began_s + DISARM_WAIT_S, self.disarm_resend_s)
        if self.state is FlightState.ARMING:
            return min(self.next_hb_s, self.next_arm_s)
        return self.next_hb_s

    def _autopilot_poll(self, ap: Autopilot, now_s: float) -> None:
        ap.board_ok = now_s - self.board_hb_s < BOARD_HEARTBEAT_LOST_S
        ap.tick(now_s)
        if ap.events:
            self._autopilot_events(ap, now_s)
        if self.state is FlightState.FLYING and not ap.want_armed:
            self._begin_disarm(now_s, 0, "disarmed by the autopilot")

    def _autopilot_events(self, ap: Autopilot, now_s: float) -> None:
        """The autopilot's events into the flight's, in the order they happened."""
        for kind, text in ap.events:
            self._event(now_s, kind, text)
        ap.events.clear()

    def summary(self) -> dict:
        st = self.stats
        n = max(1, st.samples)
        return {
            "ok": self.exit_code == 0,
            "reason": self.reason,
            "mode": "lockstep" if self.lockstep else "real time",
            "samples": st.samples,
            "sim_time_s": 0.0 if self.t0_ms is None or self.last_answer_ms < 0
            else (self.last_answer_ms - self.t0_ms) / 1000.0,
            "tracking_vs_received_nav": {
                "pos_err_rms_m": math.sqrt(st.pos_err_sq / n),
                "pos_err_max_m": st.pos_err_max,
                "vel_err_rms_m_s": math.sqrt(st.vel_err_sq / n),
            },
            "commands_sent": st.commands_sent,
            "commands_suppressed": st.commands_suppressed,
            "repeats_answered": st.repeats_answered,
            "saturated_steps": self.controller.saturated_steps,
            "desaturation_cuts": self.controller.desaturation_cuts(),
            "link": self.codec.counters.as_dict(),
            "nav_rejected": self.nav.counters.as_dict(),
            "statustext_received": st.statustext_received,
            "events": list(st.events),
            "events_dropped": st.events_dropped,
            **({} if self.autopilot is None else {"vehicle": {
                "mode": self.autopilot.mode.value, "flights": self.flights, "refused": dict(self.autopilot.errors)}}),
        }
