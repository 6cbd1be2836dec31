"""Opening what a run needs at the edges: links, signing keys, flight logs."""

from __future__ import annotations

import time
from collections.abc import Callable

from fcstack.config.signing_key import load_key
from fcstack.core.errors import InputError
from fcstack.core.params import Scenario
from fcstack.link.signing import MavlinkSigning
from fcstack.logs import FlightLogWriter
from fcstack.runtime.record import open_log
from fcstack.sim.metrics import TruthGrader
from fcstack.trajectory import make_reference
from fcstack.transport import LinkError, Transport, open_link

Progress = Callable[[str], None]


def no_progress(text: str) -> None:
    """The default ``progress``: say nothing."""


def signing_from_file(path: str | None) -> MavlinkSigning | None:
    """MAVLink 2 signing with the key in ``path`` (None: no signing), stamped by the wall clock."""
    if not path:
        return None
    return MavlinkSigning(load_key(path), clock_s=time.time)


def open_transport(conn: str) -> Transport:
    try:
        return open_link(conn)
    except LinkError as e:
        raise InputError(str(e)) from None


def open_flight_log(path: str | None, no_log: bool, kind: str, config: dict, attachments: dict,
                    lockstep: bool) -> FlightLogWriter | None:
    """The run's MCAP log (``path`` or the default name), or None with ``no_log``."""
    if no_log:
        return None
    return open_log(path, kind, config, attachments, lockstep)


def truth_grader(scenario: Scenario) -> TruthGrader | None:
    """Grades the true state against the scenario's reference (position scenarios only)."""
    return TruthGrader(make_reference(scenario.trajectory)) if scenario.mode == "position" else None
