"""The link budget of a serial connection string, checked before a flight starts."""

from __future__ import annotations

from fcstack.core.wire import DEFAULT_RPM_RATE_HZ
from fcstack.transport.endpoint import parse_endpoint
from firmware_bridge.contract import LinkBudget, check_budget, link_budget


def serial_link_budget(connection: str, control_rate_hz: int, signing: bool) -> LinkBudget | None:
    """The budget of a serial link at the contract's rates; None for a socket link.

    Raises ``BudgetError`` when either direction needs more than the contract's share of the line, and
    ``LinkError`` for a connection string that names no link.
    """
    endpoint = parse_endpoint(connection)
    if not endpoint.is_serial:
        return None
    budget = link_budget(control_rate_hz, DEFAULT_RPM_RATE_HZ, endpoint.baud, signing)
    check_budget(budget)
    return budget
