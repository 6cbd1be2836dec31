"""The link budget of a serial connection string, checked before a flight starts."""

from __future__ import annotations

from firmware_bridge.contract import DEFAULT_RPM_RATE_HZ, SERIAL_BAUD, LinkBudget, check_budget, link_budget

# Connection-string prefixes of socket links (fcstack.link.transport.open_link); anything else is a device.
_SOCKET_KINDS = frozenset(("udpin", "udp", "udpout", "tcp", "tcpin"))


def serial_baud(connection: str) -> int | None:
    """The baud rate of ``DEVICE[,BAUD]``; None for a socket link or a baud that is not a positive number
    (opening the link reports that one)."""
    kind, sep, _ = connection.strip().partition(":")
    if sep and kind.lower() in _SOCKET_KINDS:
        return None
    _, comma, baud_text = connection.strip().partition(",")
    if not comma:
        return SERIAL_BAUD
    try:
        baud = int(baud_text)
    except ValueError:
        return None
    return baud if baud > 0 else None


def serial_link_budget(connection: str, control_rate_hz: int, signing: bool) -> LinkBudget | None:
    """The budget of a serial link at the contract's rates; None for a socket link.

    Raises ``BudgetError`` when either direction needs more than the contract's share of the line.
    """
    baud = serial_baud(connection)
    if baud is None:
        return None
    budget = link_budget(control_rate_hz, DEFAULT_RPM_RATE_HZ, baud, signing)
    check_budget(budget)
    return budget
