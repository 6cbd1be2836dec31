"""Opening what a run needs at the edges: links, signing keys, flight logs, the live view and status line."""

from __future__ import annotations

import time
from collections.abc import Callable

from fcstack.config.signing_key import load_key
from fcstack.core.controller import Controller
from fcstack.core.errors import InputError
from fcstack.core.params import Scenario
from fcstack.core.taps import NO_TAP, FanOut
from fcstack.link.signing import MavlinkSigning
from fcstack.logs import TIME_BASE_LOCKSTEP, TIME_BASE_REAL_TIME, FlightLogWriter
from fcstack.runtime.gcs import GroundStations
from fcstack.runtime.idle import IdleWork
from fcstack.runtime.live import LiveView, parse_address
from fcstack.runtime.record import open_log
from fcstack.runtime.status import StatusLine
from fcstack.sim.metrics import TruthGrader
from fcstack.trajectory import make_reference
from fcstack.transport import LinkError, Transport, open_link

Progress = Callable[[str], None]
STATUS_PERIOD_S = 0.25  # how often a run hands its status line to the ``status`` callback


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
                    lockstep: bool, raw_stream: bool = False) -> FlightLogWriter | None:
    """The run's MCAP log (``path`` or the default name), or None with ``no_log``; ``raw_stream``: the
    250 Hz stream's raw MAVLink frames too (``--log-raw``)."""
    if no_log:
        return None
    return open_log(path, kind, config, attachments, lockstep, raw_stream=raw_stream)


def truth_grader(scenario: Scenario) -> TruthGrader | None:
    """Grades the true state against the scenario's reference (position scenarios only; not on a ground,
    where an operator, not the scenario, says where to fly)."""
    if scenario.mode != "position" or scenario.ground is not None:
        return None
    return TruthGrader(make_reference(scenario.trajectory))


def check_foxglove(address: str | None) -> None:
    """Refuse a bad ``--foxglove`` address before anything starts (``LiveViewError``, an InputError)."""
    if address:
        parse_address(address)


def open_live_view(address: str | None, writer: FlightLogWriter | None, lockstep: bool, kind: str,
                   progress: Progress) -> LiveView | None:
    """The Foxglove live view on ``address`` (None: none), sharing the log ``writer`` when there is one."""
    if not address:
        return None
    view = LiveView(address, writer, TIME_BASE_LOCKSTEP if lockstep else TIME_BASE_REAL_TIME, name=f"fcstack {kind}")
    progress(f"live view on {view.address} (Foxglove: Open connection, Foxglove WebSocket)")
    return view


def status_line(status: Progress | None, controller: Controller | None = None) -> StatusLine | None:
    """A tap handing the run's status line to ``status`` a few times a second (None: no status line)."""
    return None if status is None else StatusLine(status, controller, STATUS_PERIOD_S)


def idle_link(link: Transport, writer: FlightLogWriter | None, stations: GroundStations | None = None) -> Transport:
    """The link as the loop sees it: the log is written and the ground stations are served in the loop's
    waiting time (``runtime.idle``), never between a sample and its command."""
    work = ([writer.idle_work] if writer is not None else []) + ([stations.work] if stations is not None else [])
    if not work:
        return link
    return IdleWork(link, *work, wake=stations.wake if stations is not None else None)


def join_taps(*taps):
    """The given taps (None entries left out) as one: ``NO_TAP``, the only one, or a ``FanOut``."""
    present = [t for t in taps if t is not None]
    if not present:
        return NO_TAP
    return present[0] if len(present) == 1 else FanOut(*present)


def board_summary(board, grader: TruthGrader | None, interrupted: bool) -> dict:
    """A board run's summary (``BoardCore.summary``) with how it ended and, for a position scenario, the
    tracking of the true state."""
    summary = board.summary()
    summary["interrupted"] = interrupted
    if grader is not None and grader.summary() is not None:
        summary["truth"] = grader.summary()
    return summary
