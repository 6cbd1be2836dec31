"""What the state machines report to whoever records a run (a flight log, a tracking grader), declared.

The board (``sitl.board.BoardCore``) calls a ``BoardTap``; the companion (``fcstack.runtime.companion``)
calls a ``FlightTap``. ``NO_TAP`` does nothing, so the machines never test whether anyone listens.
"""

from __future__ import annotations

from typing import Protocol

from fcstack.core.params import Gains
from fcstack.core.types import NavSample, PlantState, Reference, Vec4


class BoardTap(Protocol):
    def truth(self, now_s: float, time_boot_ms: int, t_s: float, state: PlantState) -> None:
        """The true state at the start of each simulated period."""

    def applied(self, now_s: float, time_boot_ms: int, omega_rad_s: Vec4) -> None:
        """A motor command the board accepted and applied."""

    def event(self, now_s: float, kind: str, text: str) -> None:
        """Arm, disarm, watchdog, rejected input, errors."""


class FlightTap(Protocol):
    def step(self, now_s: float, sample: NavSample, ref: Reference, t_s: float, cmd: Vec4) -> None:
        """One controller step: its inputs and the motor command it produced."""

    def rpm(self, now_s: float, index: int, rpm: float) -> None:
        """A rotor speed reported by the board."""

    def event(self, now_s: float, kind: str, text: str) -> None:
        """Arm, disarm, watchdogs, board messages, errors."""

    def gains(self, now_s: float, time_boot_ms: int, gains: Gains, changes: dict, reset: bool) -> None:
        """The gains in force from the step of the sample stamped ``time_boot_ms`` on (``changes``: the
        parameters changed, by name); ``reset``: the controller was reset before that step."""


class _NoTap:
    def truth(self, now_s, time_boot_ms, t_s, state) -> None:
        pass

    def applied(self, now_s, time_boot_ms, omega_rad_s) -> None:
        pass

    def step(self, now_s, sample, ref, t_s, cmd) -> None:
        pass

    def rpm(self, now_s, index, rpm) -> None:
        pass

    def event(self, now_s, kind, text) -> None:
        pass

    def gains(self, now_s, time_boot_ms, gains, changes, reset) -> None:
        pass


NO_TAP = _NoTap()


class FanOut:
    """Several taps as one: each call goes to every tap, in order."""

    def __init__(self, *taps) -> None:
        self.taps = taps

    def truth(self, now_s, time_boot_ms, t_s, state) -> None:
        for tap in self.taps:
            tap.truth(now_s, time_boot_ms, t_s, state)

    def applied(self, now_s, time_boot_ms, omega_rad_s) -> None:
        for tap in self.taps:
            tap.applied(now_s, time_boot_ms, omega_rad_s)

    def step(self, now_s, sample, ref, t_s, cmd) -> None:
        for tap in self.taps:
            tap.step(now_s, sample, ref, t_s, cmd)

    def rpm(self, now_s, index, rpm) -> None:
        for tap in self.taps:
            tap.rpm(now_s, index, rpm)

    def event(self, now_s, kind, text) -> None:
        for tap in self.taps:
            tap.event(now_s, kind, text)

    def gains(self, now_s, time_boot_ms, gains, changes, reset) -> None:
        for tap in self.taps:
            tap.gains(now_s, time_boot_ms, gains, changes, reset)


class AppliedCommands(_NoTap):
    """A ``BoardTap`` that keeps every applied motor command, in order (for short runs and tests)."""

    def __init__(self) -> None:
        self.commands: list[Vec4] = []

    def applied(self, now_s, time_boot_ms, omega_rad_s) -> None:
        self.commands.append(omega_rad_s)
