"""The plant's end of the board firmware's second UART (framing in ``firmware/hil.h``), sans-I/O.

``PlantSide`` plays the integrated navigation unit and the motors in front of the simulated ``World``:
it sends the state before the arm once (the firmware streams it), takes the motor frames the firmware
sends, and steps the physics from the arm: in lockstep once per answered sample, in real time once per
period with the latest speeds held, sending each period's navigation sample (with the rotor speeds at
the RAW_RPM rate only: QEMU's UART model takes about 50 us per byte). The rules of who may answer what live in the
firmware; this side only simulates, and reports to its ``BoardTap`` as ``BoardCore`` does (the true state
each period, the speeds applied, the events), so the same ``TruthGrader`` and flight log serve both.
"""

from __future__ import annotations

import copy
import math
import struct
from collections import deque
from dataclasses import dataclass, field

from fastcrc.crc16 import mcrf4xx

from fcstack.core.params import Scenario, Vehicle
from fcstack.core.taps import NO_TAP, BoardTap
from fcstack.core.wire import DEFAULT_RPM_RATE_HZ
from fcstack.link.signing import unix_to_ticks
from sitl.board import EVENTS_KEPT
from sitl.world import World

SYNC = b"\xa5\x5a"
CONFIG, NAV, END, SIGNING, MOTOR, STATUS = 0x01, 0x02, 0x03, 0x04, 0x81, 0x82
TICK_NONE = 0xFFFFFFFF
MOTOR_LOG_KEPT = 1000  # the newest motor frames, for tests and post-mortems (the log has every one)
WHY = ("command", "arm", "disarm", "watchdog", "no_progress", "end")
# hil.c's hal_report, in order.
STATUS_FIELDS = (
    "samples_sent", "resends", "commands_applied", "reject_mask", "reject_time", "reject_nonfinite",
    "reject_negative", "reject_above_max", "commands_stale", "commands_while_disarmed", "wrong_source",
    "arm_refused", "watchdogs", "no_progress", "nav_dropped", "frames", "parse_errors", "ignored",
    "plant_bad_frames", "frame_cycles_n", "frame_cycles_max", "frame_cycles_mean", "cmd_cycles_n",
    "cmd_cycles_max", "cmd_cycles_mean", "cycles_hz", "cycles_kind", "watchdog_after_ms", "watchdog_poll_gap_ms", "last_why", "armed",
    "misaddressed", "mavlink1_rejected", "signed_unexpected", "companions",
)
_NAV = struct.Struct("<I13f")
_ROTORS = struct.Struct("<4f")
_CONFIG = struct.Struct("<BBHf")
_MOTOR = struct.Struct("<IBB4f")
_STATUS = struct.Struct(f"<{len(STATUS_FIELDS)}I")


class PlantLinkError(ValueError):
    """A plant-link frame that cannot be built."""


def frame(kind: int, payload: bytes) -> bytes:
    if len(payload) > 255:
        raise PlantLinkError(f"payload of {len(payload)} bytes: at most 255")
    body = bytes((kind, len(payload))) + payload
    return SYNC + body + struct.pack("<H", mcrf4xx(body, 0xFFFF))


def config_frame(lockstep: bool, period_ms: int, omega_max_rad_s: float) -> bytes:
    return frame(CONFIG, _CONFIG.pack(1 if lockstep else 0, 0, period_ms, omega_max_rad_s))


def nav_frame(tick: int, q, omega, pos, vel, rotors=None) -> bytes:
    payload = _NAV.pack(tick, *q, *omega, *pos, *vel)
    return frame(NAV, payload if rotors is None else payload + _ROTORS.pack(*rotors))


def signing_frame(key: bytes, now_10us: int) -> bytes:
    """Turn on the firmware's MAVLink signing; ``now_10us``: the signing clock (10 us units since 2015)."""
    if len(key) != 32:
        raise PlantLinkError(f"signing key must be 32 bytes, got {len(key)}")
    return frame(SIGNING, key + struct.pack("<Q", now_10us))


def end_frame(failed: bool) -> bytes:
    return frame(END, bytes((1 if failed else 0,)))


@dataclass(frozen=True, slots=True)
class Motor:
    answers_tick: int
    armed: bool
    why: str
    omega_rad_s: tuple[float, float, float, float]


class FrameReader:
    """Splits the firmware's byte stream into (kind, payload); bad frames are counted and skipped."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        buf = self.buf
        buf += data
        out = []
        while True:
            i = buf.find(SYNC)
            if i < 0:
                del buf[:max(0, len(buf) - 1)]
                return out
            if i:
                del buf[:i]
            if len(buf) < 4 or len(buf) < 6 + buf[3]:
                return out
            n = buf[3]
            body = bytes(buf[2:4 + n])
            (crc,) = struct.unpack_from("<H", buf, 4 + n)
            if mcrf4xx(body, 0xFFFF) != crc:
                self.bad += 1
                del buf[:1]
                continue
            del buf[:6 + n]
            out.append((body[0], body[2:]))


def decode_motor(payload: bytes) -> Motor:
    tick, armed, why, *omega = _MOTOR.unpack(payload)
    return Motor(tick, bool(armed), WHY[why] if why < len(WHY) else str(why), tuple(omega))


def decode_status(payload: bytes) -> dict[str, int]:
    return dict(zip(STATUS_FIELDS, _STATUS.unpack(payload)))


@dataclass
class PlantStats:
    ticks: int = 0
    motor_frames: int = 0
    stale_motor: int = 0  # lockstep answers for another tick than the current one (the firmware never sends them)
    late_periods: int = 0
    events: deque = field(default_factory=lambda: deque(maxlen=EVENTS_KEPT))
    events_dropped: int = 0  # oldest events let go once EVENTS_KEPT were kept


class PlantSide:
    """The world behind the firmware. ``outbox``: frames for the firmware; ``done`` once the run is over."""

    def __init__(self, vehicle: Vehicle, scenario: Scenario, lockstep: bool, now_s: float,
                 duration_s: float | None = None, signing_key: bytes | None = None,
                 unix_time_s: float = 0.0, tap: BoardTap = NO_TAP) -> None:
        """``signing_key``: turn on the firmware's signing, its clock set to ``unix_time_s`` (Unix time now)."""
        self.scenario, self.lockstep = scenario, lockstep
        self.tap = tap
        self.world = World(vehicle, scenario)
        # Read from a copy: reading the sensor steps its noise (as BoardCore does).
        self._prearm = copy.deepcopy(self.world.sensor).measure()
        self.duration_s = duration_s if duration_s is not None else scenario.duration_s
        self.period_s = 1.0 / scenario.control_hz
        self.period_ms = 1000 // scenario.control_hz
        self.rpm_every = max(1, scenario.control_hz // DEFAULT_RPM_RATE_HZ)
        self.omega_max = vehicle.omega_max_rad_s
        self.cmd = self.world.rotor_rad_s
        pos, vel, q, w = self._prearm
        self.outbox: list[bytes] = [config_frame(lockstep, self.period_ms, self.omega_max),
                                    nav_frame(TICK_NONE, q, w, pos, vel, self.cmd)]
        if signing_key is not None:  # the board's clock for signing, as GPS time would give it
            self.outbox.insert(1, signing_frame(signing_key, unix_to_ticks(unix_time_s)))
        self.reader = FrameReader()
        self.stats = PlantStats()
        self.status: dict[str, int] = {}
        self.motor_log: deque[tuple[float, Motor]] = deque(maxlen=MOTOR_LOG_KEPT)
        self.armed = False
        self.done = False
        self.failed = False
        self.reason = ""
        self.start_s = now_s
        self.next_tick_s = math.inf

    def _event(self, now_s: float, kind: str, text: str) -> None:
        if len(self.stats.events) == EVENTS_KEPT:
            self.stats.events_dropped += 1
        self.stats.events.append({"t_wall_s": round(now_s - self.start_s, 6), "t_sim_s": self.world.t_s,
                                  "kind": kind, "text": text})
        self.tap.event(now_s, kind, text)

    def _send_sample(self) -> None:
        s = self.world.sample()
        tick = self.world.tick
        self.outbox.append(nav_frame(tick, s.q_body_to_ned, s.omega_body_rad_s, s.pos_ned_m, s.vel_ned_m_s,
                                     self.world.rotor_rad_s if tick % self.rpm_every == 0 else None))

    def _record_truth(self, now_s: float) -> None:
        w = self.world
        self.tap.truth(now_s, w.time_boot_ms, w.t_s, w.state)

    def _advance(self, now_s: float) -> bool:
        """One control period; False once the run is over."""
        self.world.advance(self.cmd)
        self.stats.ticks += 1
        self._record_truth(now_s)
        if not self.world.finite():
            self._end(now_s, True, "the simulated state is no longer finite")
            return False
        if self.world.t_s > self.duration_s + 1e-9:
            self._end(now_s, False, f"duration {self.duration_s:g} s reached")
            return False
        return True

    def _end(self, now_s: float, failed: bool, reason: str) -> None:
        self.outbox.append(end_frame(failed))
        self.finish(now_s, failed, reason)

    def finish(self, now_s: float, failed: bool, reason: str) -> None:
        if not self.done:
            self.done, self.failed, self.reason = True, failed, reason
            self._event(now_s, "error" if failed else "info", reason)

    # --- inputs -------------------------------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> None:
        for kind, payload in self.reader.feed(data):
            if kind == STATUS:
                self.status = decode_status(payload)
            elif kind == MOTOR:
                self._on_motor(decode_motor(payload), now_s)

    def _on_motor(self, m: Motor, now_s: float) -> None:
        self.stats.motor_frames += 1
        self.motor_log.append((now_s, m))
        if self.done:
            return
        if m.why == "arm" and not self.armed:
            self.armed = True
            self._event(now_s, "arm", "armed: physics starts")
            self.next_tick_s = now_s + self.period_s
            self._record_truth(now_s)
            self._send_sample()
            return
        if not m.armed:
            if self.armed:
                self.armed = False
                self.cmd = (0.0, 0.0, 0.0, 0.0)
                failed = m.why in ("watchdog", "no_progress")
                self.finish(now_s, failed, f"the firmware disarmed ({m.why}) at t = {self.world.t_s:.3f} s")
            return
        if m.why != "command":
            return
        self.cmd = m.omega_rad_s
        self.tap.applied(now_s, self.world.time_boot_ms, m.omega_rad_s)
        if self.lockstep:
            if m.answers_tick != self.world.tick:
                self.stats.stale_motor += 1
                return
            if self._advance(now_s):
                self._send_sample()

    # --- time ---------------------------------------------------------------------------------------

    def poll(self, now_s: float) -> float:
        """Do what is due at ``now_s``; the time of the next thing due."""
        if self.done or not self.armed or self.lockstep:
            return math.inf
        if now_s >= self.next_tick_s:
            if now_s - self.next_tick_s > self.period_s:
                self.stats.late_periods += 1
            self.next_tick_s += self.period_s
            if self._advance(now_s):
                self._send_sample()
        return self.next_tick_s
