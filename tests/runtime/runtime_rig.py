"""A BoardCore and a Companion wired back to back in one process: fake clock, no sockets, no delay.

Every datagram the board produces passes through ``to_companion(datagram, rig)`` (default: as is),
and every one the companion produces through ``to_board``; either hook returns what to deliver
instead (nothing, a changed copy, crafted bytes). ``forge`` frames messages under the board's
identity (with its own sequence numbers). Every ACTUATOR_OUTPUT_STATUS the companion produces is
decoded into ``commands`` so tests can check each value that went out.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.taps import AppliedCommands, FanOut
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.link.signing import MavlinkSigning
from fcstack.runtime.companion import Companion
from fcstack.sim.metrics import TruthGrader
from fcstack.trajectory import make_reference
from sitl.board import BoardCore

TICK_S = 0.0005  # the fake clock's step: fine against the 4 ms control period and the watchdogs
Q_LEVEL = (1.0, 0.0, 0.0, 0.0)
_SAMPLE_IDS = (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)


class RecordingController:
    """The real TLC controller, remembering every navigation sample it was given and what it answered."""

    def __init__(self, inner, broken_after: int | None = None, broken_value=math.nan):
        self.inner = inner
        self.dt, self.structure = inner.dt, inner.structure
        self.navs: list = []
        self.broken_after, self.broken_value = broken_after, broken_value

    @property
    def saturated(self) -> bool:
        return self.inner.saturated

    @property
    def saturated_steps(self) -> int:
        return self.inner.saturated_steps

    def telemetry(self) -> dict:
        return self.inner.telemetry()

    def desaturation_cuts(self) -> dict:
        return self.inner.desaturation_cuts()

    def step(self, nav, ref, t_s):
        self.navs.append(nav)
        cmd = self.inner.step(nav, ref, t_s)
        if self.broken_after is not None and len(self.navs) > self.broken_after:
            return (cmd[0], self.broken_value, cmd[2], cmd[3])
        return cmd


class Rig:
    def __init__(self, *, lockstep: bool = False, scenario: str = "hover", duration_s: float = 1.0,
                 board_duration_s: float | None = None, to_companion=None, to_board=None,
                 controller_kw: dict | None = None, key: bytes | None = None):
        self.vehicle, gains, self.scenario = load_vehicle(), load_gains(), load_scenario(scenario)
        self.t = 0.0
        self._k = 0

        def signing():  # signing timestamps follow the fake clock, from an arbitrary date
            return None if key is None else MavlinkSigning(key, clock_s=lambda: 1.7e9 + self.t)

        self.applied, self.grader = AppliedCommands(), TruthGrader(make_reference(self.scenario.trajectory))
        self.board = BoardCore(self.vehicle, self.scenario, lockstep, 0.0,
                               board_duration_s if board_duration_s is not None else duration_s + 5.0,
                               codec=MavlinkCodec(*BOARD, signing=signing(), peer=COMPANION, datagrams=True),
                               tap=FanOut(self.applied, self.grader))
        self.controller = RecordingController(
            TlcController(self.vehicle, gains, self.scenario.control_hz, self.scenario.mode), **(controller_kw or {}))
        self.comp = Companion(self.controller, make_reference(self.scenario.trajectory), duration_s, 0.0,
                              self.vehicle.omega_max_rad_s, MavlinkCodec(*COMPANION, signing=signing(), peer=BOARD, datagrams=True))
        self.to_companion, self.to_board = to_companion, to_board
        self.forge = MavlinkCodec(*BOARD, signing=signing())
        self._spy = MavlinkCodec(0, 0, monitor=True)  # decodes whatever the companion sends
        self._peek = MavlinkCodec(0, 0, monitor=True)
        self.commands: list[tuple[float, int, tuple]] = []  # (t, time_boot_ms, omega) as sent
        self.disarm_sent_s: float | None = None
        self.sample_stamps: list[int] = []  # time_boot_ms of every sample datagram the board produced
        self.last_sample_s = 0.0  # when the companion last received an unmodified board sample

    # --- crafting -----------------------------------------------------------------------------------

    def sample(self, stamp_ms: int, q=Q_LEVEL, omega=(0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0),
               vel=(0.0, 0.0, 0.0)) -> bytes:
        """A navigation sample datagram (both halves) under the board's identity."""
        return self.forge.attitude_quaternion(stamp_ms, q, omega) + self.forge.local_position_ned(stamp_ms, pos, vel)

    def messages(self, datagram: bytes) -> list:
        """The messages in a datagram, decoded without touching either end's codec."""
        return self._peek.feed(datagram)

    @staticmethod
    def sample_stamp(datagram: bytes) -> int | None:
        """``time_boot_ms`` of a board sample datagram (attitude first), None for anything else."""
        if len(datagram) > 14 and datagram[0] == 0xFD and datagram[7] == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return int.from_bytes(datagram[10:14], "little")
        return None

    # --- running ------------------------------------------------------------------------------------

    def inject(self, data: bytes) -> None:
        self.comp.receive(data, self.t)
        self._exchange()

    def _exchange(self) -> None:
        board, comp, t = self.board, self.comp, self.t
        while board.outbox or comp.outbox:
            out, board.outbox[:] = list(board.outbox), []
            for d in out:
                stamp = self.sample_stamp(d)
                if stamp is not None:
                    self.sample_stamps.append(stamp)
                for d2 in (self.to_companion(d, self) if self.to_companion else (d,)):
                    if d2 is d and stamp is not None:
                        self.last_sample_s = t
                    comp.receive(d2, t)
            out, comp.outbox[:] = list(comp.outbox), []
            for d in out:
                for m in self._spy.feed(d):
                    if m.id == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
                        self.commands.append((t, m.time_usec // 1000, tuple(m.actuator[:4])))
                    elif (m.id == mavlink.MAVLINK_MSG_ID_COMMAND_LONG and m.param1 == 0.0
                          and self.disarm_sent_s is None):
                        self.disarm_sent_s = t
                for d2 in (self.to_board(d, self) if self.to_board else (d,)):
                    board.receive(d2, t)

    def run(self, until_s: float = 30.0) -> Rig:
        """Step the fake clock until the companion is done (or ``until_s``)."""
        while not self.comp.done and self.t < until_s:
            if not self.board.done:
                self.board.poll(self.t)
            self.comp.poll(self.t)
            self._exchange()
            self._k += 1
            self.t = self._k * TICK_S
        return self

    def run_for(self, seconds: float) -> Rig:
        return self.run(self.t + seconds)

    # --- checks -------------------------------------------------------------------------------------

    def assert_commands_sane(self) -> None:
        om = self.vehicle.omega_max_rad_s
        assert self.commands, "no motor command was sent"
        for t, _, omega in self.commands:
            assert all(math.isfinite(w) and 0.0 <= w <= om for w in omega), (t, omega)

    def assert_flew_ok(self, pos_err_max_m: float = 0.05) -> None:
        s, b = self.comp.summary(), self.board.summary()
        assert s["ok"], s["reason"]
        assert "complete" in s["reason"]
        assert s["tracking_vs_received_nav"]["pos_err_max_m"] < pos_err_max_m
        assert self.grader.summary()["pos_err_max_m"] < pos_err_max_m
        assert b["commands_rejected"] == {}
        self.assert_commands_sane()
