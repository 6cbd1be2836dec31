"""The serial link's budget under the wire contract: bytes per second each way against the line.

The contract's numbers themselves live in ``fcstack.core.wire``.
"""

from __future__ import annotations

from dataclasses import dataclass

from fcstack.core.wire import (
    BUDGET_LIMIT,
    DEFAULT_CONTROL_RATE_HZ,
    DEFAULT_RPM_RATE_HZ,
    FRAME_BYTES_MAX,
    HEARTBEAT_RATE_HZ,
    MAVLINK2_SIGNATURE_BYTES,
    MOTOR_COUNT,
    RAW_RPM_INDEX0_FRAME_BYTES_MAX,
    SERIAL_BAUD,
    UART_BITS_PER_BYTE,
    MsgId,
)


class ContractError(ValueError):
    """An input that the wire contract does not allow."""


class BudgetError(ContractError):
    """A direction of the serial link would need more than its allowed share of the line."""


def control_period_ms(control_rate_hz: float) -> int:
    """The control period, which the contract requires to be a whole number of milliseconds."""
    if not control_rate_hz > 0:
        raise ContractError(f"control rate must be positive, got {control_rate_hz!r} Hz")
    period_ms = 1000.0 / control_rate_hz
    if abs(period_ms - round(period_ms)) > 1e-9:
        raise ContractError(
            f"control rate {control_rate_hz:g} Hz gives a {period_ms:.4g} ms period; it must be whole ms"
        )
    return round(period_ms)


@dataclass(frozen=True, slots=True)
class LinkBudget:
    """Steady-state serial traffic each way against the line's capacity (worst-case frame sizes)."""

    control_rate_hz: float
    rpm_rate_hz: float
    baud: int
    signing: bool
    down_bytes_s: float  # board -> companion
    up_bytes_s: float  # companion -> board
    capacity_bytes_s: float

    @property
    def down_fraction(self) -> float:
        return self.down_bytes_s / self.capacity_bytes_s

    @property
    def up_fraction(self) -> float:
        return self.up_bytes_s / self.capacity_bytes_s

    def summary(self) -> str:
        return (
            f"{self.control_rate_hz:g} Hz control, {self.rpm_rate_hz:g} Hz rpm, {self.baud} baud, "
            f"signing {'on' if self.signing else 'off'}: down {self.down_bytes_s:.0f} B/s "
            f"({100 * self.down_fraction:.1f} %), up {self.up_bytes_s:.0f} B/s "
            f"({100 * self.up_fraction:.1f} %) of {self.capacity_bytes_s:.0f} B/s"
        )


def link_budget(
    control_rate_hz: float = DEFAULT_CONTROL_RATE_HZ,
    rpm_rate_hz: float = DEFAULT_RPM_RATE_HZ,
    baud: int = SERIAL_BAUD,
    signing: bool = False,
) -> LinkBudget:
    """Bytes per second each way for the contract's streams; COMMAND_LONG/ACK and STATUSTEXT are rare."""
    control_period_ms(control_rate_hz)
    if not rpm_rate_hz >= 0:
        raise ContractError(f"rpm rate must be zero or positive, got {rpm_rate_hz!r} Hz")
    if not (isinstance(baud, int) and baud > 0):
        raise ContractError(f"baud must be a positive integer, got {baud!r}")
    sig = MAVLINK2_SIGNATURE_BYTES if signing else 0
    nav_sample = (
        FRAME_BYTES_MAX[MsgId.ATTITUDE_QUATERNION] + FRAME_BYTES_MAX[MsgId.LOCAL_POSITION_NED] + 2 * sig
    )
    rpm_set = RAW_RPM_INDEX0_FRAME_BYTES_MAX + (MOTOR_COUNT - 1) * FRAME_BYTES_MAX[MsgId.RAW_RPM]
    rpm_set += MOTOR_COUNT * sig
    heartbeat = FRAME_BYTES_MAX[MsgId.HEARTBEAT] + sig
    command = FRAME_BYTES_MAX[MsgId.ACTUATOR_OUTPUT_STATUS] + sig
    return LinkBudget(
        control_rate_hz=control_rate_hz,
        rpm_rate_hz=rpm_rate_hz,
        baud=baud,
        signing=signing,
        down_bytes_s=control_rate_hz * nav_sample + rpm_rate_hz * rpm_set + HEARTBEAT_RATE_HZ * heartbeat,
        up_bytes_s=control_rate_hz * command + HEARTBEAT_RATE_HZ * heartbeat,
        capacity_bytes_s=baud / UART_BITS_PER_BYTE,
    )


def check_budget(budget: LinkBudget, limit: float = BUDGET_LIMIT) -> None:
    """Raise BudgetError when either direction needs more than ``limit`` of the line."""
    for name, need, fraction in (
        ("board->companion", budget.down_bytes_s, budget.down_fraction),
        ("companion->board", budget.up_bytes_s, budget.up_fraction),
    ):
        if fraction > limit:
            raise BudgetError(
                f"{name} needs {need:.0f} B/s, {100 * fraction:.1f} % of {budget.capacity_bytes_s:.0f} B/s "
                f"at {budget.baud} baud (limit {100 * limit:.0f} %): lower the control rate or raise the baud"
            )
