"""The companion side of the wire contract as a sans-I/O state machine: bytes and wall time in, bytes out.

waiting (heartbeats, until the board's heartbeat) -> arming (COMMAND_LONG arm, repeated until the ACK)
-> flying (each complete navigation sample after the ACK is answered at once with
ACTUATOR_OUTPUT_STATUS; simulated time 0 is the first of them) -> disarming -> done.

The controller is called as ``controller.step(nav, reference(t), t)``; everything about links, clocks
and watchdogs stays here. Navigation watchdog: no complete sample for 100 ms while armed (2 s in
lockstep, which the board announces in its heartbeat) -> stop commanding, send disarm, fail.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from fcstack.link.codec import BOARD, COMPANION, MavlinkCodec
from fcstack.link.nav import NavAssembler, Repeat
from fcstack.types import NavSample, Reference

NAV_WATCHDOG_S = 0.1
LOCKSTEP_NO_PROGRESS_S = 2.0
HEARTBEAT_PERIOD_S = 1.0
ARM_RETRY_S = 0.1  # well inside the board's 200 ms command watchdog, should an ACK be lost
ARM_TIMEOUT_S = 5.0
DISARM_WAIT_S = 1.0
CUSTOM_MODE_LOCKSTEP = 1


@dataclass
class FlightStats:
    samples: int = 0
    repeats_answered: int = 0
    commands_sent: int = 0
    commands_suppressed: int = 0  # non-finite or out-of-range outputs never sent
    pre_arm_samples: int = 0
    board_rpm: list = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    pos_err_sq: float = 0.0
    pos_err_max: float = 0.0
    vel_err_sq: float = 0.0
    events: list = field(default_factory=list)
    statustext: list = field(default_factory=list)


class Companion:
    def __init__(
        self,
        controller,
        reference: Callable[[float], Reference],
        duration_s: float,
        now_s: float,
        omega_max_rad_s: float,
        codec: MavlinkCodec | None = None,
        lockstep: bool | None = None,
        tap=None,
    ):
        self.controller, self.reference, self.duration_s = controller, reference, duration_s
        self.omega_max = omega_max_rad_s
        self.codec = codec or MavlinkCodec(*COMPANION, peer=BOARD)
        self.nav = NavAssembler()
        self.lockstep_forced = lockstep
        self.lockstep = bool(lockstep)
        self.tap = tap  # optional recorder: tap(kind, now_s, payload)
        self.start_s = now_s
        self.state = "waiting"
        self.outbox: list[bytes] = []
        self.stats = FlightStats()
        self.done = False
        self.exit_code = 0
        self.reason = ""
        self.next_hb_s = now_s
        self.next_arm_s = now_s
        self.last_nav_s = now_s
        self.t0_ms: int | None = None
        self.last_answer: bytes = b""
        self.last_answer_ms = -1
        self.answered = False  # set when receive() answered a sample: the loop measures latency on it
        self.board_seen = False
        self.arm_start_s = now_s
        self.last_sample_s = now_s
        self.period_ms = max(1, round(getattr(controller, "dt", 0.004) * 1000))
        self.pre_arm_last: NavSample | None = None
        self.disarm_deadline = 0.0

    def _event(self, now_s: float, kind: str, text: str) -> None:
        self.stats.events.append({"t_wall_s": round(now_s - self.start_s, 6), "kind": kind, "text": text})
        if self.tap:
            self.tap("event", now_s, {"kind": kind, "text": text})

    def _heartbeat(self) -> bytes:
        return self.codec.heartbeat(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID)

    def _begin_disarm(self, now_s: float, exit_code: int, reason: str) -> None:
        if self.state in ("disarming", "done"):
            return
        self.exit_code, self.reason = exit_code, reason
        self._event(now_s, "error" if exit_code else "info", reason)
        if self.state in ("flying", "arming"):
            self.outbox.append(self.codec.command_long_arm(False, *BOARD))
            self.state = "disarming"
            self.disarm_deadline = now_s + DISARM_WAIT_S
        else:
            self._end()

    def _end(self) -> None:
        self.state = "done"
        self.done = True

    def fail(self, now_s: float, reason: str) -> None:
        """End at once with a failure (nothing more can be sent: no board, or the link is gone)."""
        self.exit_code, self.reason = 1, reason
        self._event(now_s, "error", reason)
        self._end()

    def abort(self, now_s: float, reason: str) -> None:
        """Stop from outside (a signal, a closed link): disarm if armed, exit non-zero."""
        self._begin_disarm(now_s, 1, reason)

    # --- inputs -------------------------------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> None:
        self.answered = False
        for msg in self.codec.feed(data):
            mid = type(msg).id  # not msg.id: STATUSTEXT, RAW_IMU... have a field named id
            if mid == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION or mid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                got = self.nav.push(msg, self._max_stamp_ms(now_s))
                if got is not None:
                    self.last_sample_s = now_s
                    self._on_sample(got, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                self._on_heartbeat(msg, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_ACK:
                self._on_ack(msg, now_s)
            elif mid == mavlink.MAVLINK_MSG_ID_RAW_RPM:
                if 0 <= msg.index < 4 and math.isfinite(msg.frequency):
                    self.stats.board_rpm[msg.index] = msg.frequency
                    if self.tap:
                        self.tap("rpm", now_s, (msg.index, msg.frequency))
            elif mid == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
                text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
                self.stats.statustext.append(text)
                self._event(now_s, "info", f"board: {text}")

    def _on_heartbeat(self, msg, now_s: float) -> None:
        if not self.board_seen:
            self.board_seen = True
            self._event(now_s, "info", "board heartbeat seen")
        if self.lockstep_forced is None:
            self.lockstep = bool(msg.custom_mode & CUSTOM_MODE_LOCKSTEP)
        if msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            if self.state == "arming":  # the ACK was lost, but the board says it is armed
                self._armed(now_s, "armed (from the board's heartbeat)")
        else:
            if self.state == "flying":
                self._event(now_s, "disarm", "the board reports it is disarmed")
                self.exit_code, self.reason = 1, "the board disarmed during the flight"
                self._end()
            elif self.state == "disarming":
                self._event(now_s, "disarm", "disarmed")
                self._end()

    def _on_ack(self, msg, now_s: float) -> None:
        if msg.command != mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            return
        if self.state == "arming":
            if msg.result == mavlink.MAV_RESULT_ACCEPTED:
                self._armed(now_s, "armed")
            else:
                self._begin_disarm(now_s, 1, f"the board refused to arm (MAV_RESULT {msg.result})")
        elif self.state == "disarming":
            self._event(now_s, "disarm", "disarmed")
            self._end()

    def _max_stamp_ms(self, now_s: float) -> int | None:
        """The latest plausible stamp: the last one plus the wall time since (at least one period, for
        lockstep), plus two periods and 10 ms of slack. A corrupted or forged stamp far ahead is refused."""
        last = self.nav.last_time_boot_ms
        if last is None:
            return None
        elapsed_ms = max(self.period_ms, (now_s - self.last_sample_s) * 1000.0)
        return last + int(elapsed_ms) + 3 * self.period_ms + 10

    def _armed(self, now_s: float, text: str) -> None:
        self.state = "flying"
        self.last_nav_s = now_s
        self._event(now_s, "arm", text)

    def _on_sample(self, s: NavSample | Repeat, now_s: float) -> None:
        if self.state != "flying":
            self.stats.pre_arm_samples += 1
            if isinstance(s, NavSample):
                self.pre_arm_last = s
            return
        if isinstance(s, Repeat):
            if s.time_boot_ms == self.last_answer_ms and self.last_answer:
                self.outbox.append(self.last_answer)
                self.stats.repeats_answered += 1
                self.answered = True
                return
            held = self.pre_arm_last
            if self.t0_ms is not None or held is None or held.time_boot_ms != s.time_boot_ms:
                return
            # Lockstep re-sent the first sample after the arm, which arrived before we knew we were armed.
            s = held
        self.last_nav_s = now_s
        if self.t0_ms is None:
            self.t0_ms = s.time_boot_ms
        t = (s.time_boot_ms - self.t0_ms) / 1000.0
        if t > self.duration_s + 1e-9:
            self._begin_disarm(now_s, 0, f"flight of {self.duration_s:g} s complete")
            return
        ref = self.reference(t)
        cmd = self.controller.step(s, ref, t)
        st = self.stats
        st.samples += 1
        if ref.euler_rad is None:
            pe = math.dist(s.pos_ned_m, ref.pos_ned_m)
            st.pos_err_sq += pe * pe
            st.pos_err_max = max(st.pos_err_max, pe)
            ve = math.dist(s.vel_ned_m_s, ref.vel_ned_m_s)
            st.vel_err_sq += ve * ve
        if self.tap:
            self.tap("step", now_s, (s, ref, t, cmd))
        om = self.omega_max
        if not all(math.isfinite(w) and 0.0 <= w <= om for w in cmd):
            st.commands_suppressed += 1
            if st.commands_suppressed == 1:
                self._event(now_s, "error", f"controller output {cmd} out of range: not sent")
            return
        out = self.codec.actuator_output_status(s.time_boot_ms, cmd)
        self.outbox.append(out)
        self.last_answer, self.last_answer_ms = out, s.time_boot_ms
        st.commands_sent += 1
        self.answered = True
        if t >= self.duration_s - 1e-9:
            self._begin_disarm(now_s, 0, f"flight of {self.duration_s:g} s complete")

    # --- time ---------------------------------------------------------------------------------------

    def poll(self, now_s: float) -> float:
        if self.done:
            return now_s
        if now_s >= self.next_hb_s:
            self.outbox.append(self._heartbeat())
            self.next_hb_s = now_s + HEARTBEAT_PERIOD_S
        if self.state == "waiting" and self.board_seen:
            self.state = "arming"
            self.next_arm_s = self.arm_start_s = now_s
        if self.state == "arming" and now_s - self.arm_start_s > ARM_TIMEOUT_S:
            self._begin_disarm(now_s, 1, f"the board did not acknowledge the arm command within {ARM_TIMEOUT_S:g} s")
            return now_s
        if self.state == "arming" and now_s >= self.next_arm_s:
            self.outbox.append(self.codec.command_long_arm(True, *BOARD))
            self.next_arm_s = now_s + ARM_RETRY_S
        if self.state == "flying":
            limit = LOCKSTEP_NO_PROGRESS_S if self.lockstep else NAV_WATCHDOG_S
            if now_s - self.last_nav_s >= limit:
                self._begin_disarm(now_s, 1, f"navigation lost: no complete sample for {now_s - self.last_nav_s:.3f} s"
                                   f" (limit {limit:g} s); motor commands stopped, disarm sent")
                return now_s
            return min(self.next_hb_s, self.last_nav_s + limit)
        if self.state == "disarming":
            if now_s >= self.disarm_deadline:
                self._end()
                return now_s
            return min(self.next_hb_s, self.disarm_deadline)
        if self.state == "arming":
            return min(self.next_hb_s, self.next_arm_s)
        return self.next_hb_s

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
            "saturated_steps": getattr(getattr(self.controller, "motors", None), "saturated_count", 0),
            "desaturation_cuts": self.controller.motors.cut_steps() if hasattr(self.controller, "motors") else {},
            "link": self.codec.counters.as_dict(),
            "nav_rejected": self.nav.counters.as_dict(),
            "events": st.events,
        }
