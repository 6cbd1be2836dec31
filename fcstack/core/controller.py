"""What the companion asks of a controller: the one interface between the runtime and ``fcstack.control``."""

from __future__ import annotations

from typing import Protocol

from fcstack.core.types import NavSample, Reference, Vec4


class Controller(Protocol):
    dt: float  # control period, s
    structure: str  # "improved" | "traditional"

    def step(self, nav: NavSample, ref: Reference, t_s: float) -> Vec4:
        """Motor speed command Omega_1..4 (rad/s) answering one navigation sample."""

    def telemetry(self) -> dict:
        """The last step's sub-loop values, for the flight log."""

    @property
    def saturated(self) -> bool:
        """The last step's motor allocation could not meet the command."""

    @property
    def saturated_steps(self) -> int:
        """Steps in which the motor allocation could not meet the command."""

    def desaturation_cuts(self) -> dict:
        """Steps in which the allocation cut each priority level (roll_pitch, yaw, thrust)."""
