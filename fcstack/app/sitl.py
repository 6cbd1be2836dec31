"""``fcstack sitl``: the bundled plant as the board and navigation unit, served over UDP or TCP."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path

from fcstack.app.common import (
    Progress,
    board_summary,
    check_foxglove,
    idle_link,
    join_taps,
    no_progress,
    open_flight_log,
    open_live_view,
    open_transport,
    signing_from_file,
    status_line,
    truth_grader,
)
from fcstack.app.fly import DEFAULT_PORT, LOCKSTEP_SPIN_S
from fcstack.app.realtime import apply_realtime, describe_realtime
from fcstack.config import load_scenario, load_vehicle
from fcstack.core.errors import InputError
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.loop import run
from fcstack.runtime.record import Recorder
from fcstack.transport import LinkClosed, UdpTransport
from sitl.board import BoardCore

REAL_TIME_WAKE_EARLY_S = 0.0005
# Without --scenario: in real time the vehicle waits on the ground for an operator; in lockstep (scripted,
# repeatable flights: the demo, tests, benchmarks) it starts airborne at hover trim as it always has.
DEFAULT_SCENARIO_REAL_TIME = "ground"
DEFAULT_SCENARIO_LOCKSTEP = "hover"


@dataclass(frozen=True, slots=True)
class SitlOptions:
    listen: str = f"udpin:127.0.0.1:{DEFAULT_PORT}"
    lockstep: bool = False
    duration_s: float | None = None  # None: the scenario's
    signing_key: str | None = None
    ready_file: str | None = None  # the bound address is written here once listening
    vehicle: str | None = None
    scenario: str | None = None  # None: see default_scenario
    log: str | None = None
    no_log: bool = False
    realtime_priority: int | None = None  # SCHED_FIFO priority, memory locked (None: normal scheduling)
    cpu: int | None = None  # pin to this core
    foxglove: str | None = None  # HOST:PORT: stream the true state live to Foxglove
    quiet: bool = False  # no status line
    log_raw: bool = False  # the 250 Hz stream's raw MAVLink frames in the log too


def default_scenario(opts: SitlOptions) -> str:
    """The scenario to serve: the one asked for, else ground in real time and hover in lockstep."""
    if opts.scenario is not None:
        return opts.scenario
    return DEFAULT_SCENARIO_LOCKSTEP if opts.lockstep else DEFAULT_SCENARIO_REAL_TIME


def run_sitl(opts: SitlOptions, progress: Progress = no_progress, status: Progress = no_progress) -> dict:
    """Serve the plant until the run ends; its summary. ``status``: where the status line goes, a few
    times a second (unless ``opts.quiet``)."""
    check_foxglove(opts.foxglove)
    vehicle, scenario = load_vehicle(opts.vehicle), load_scenario(default_scenario(opts))
    if opts.duration_s is not None and not opts.duration_s > 0:
        raise InputError("--duration must be > 0")
    signing = signing_from_file(opts.signing_key)
    realtime = apply_realtime(opts.realtime_priority, opts.cpu)
    if realtime:
        progress(f"real-time scheduling: {describe_realtime(realtime)}")
    link = open_transport(opts.listen)
    try:
        writer = open_flight_log(opts.log, opts.no_log, "sitl",
                                 {"scenario": scenario.name, "lockstep": opts.lockstep,
                                  "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz},
                                 {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text},
                                 opts.lockstep, opts.log_raw)
    except BaseException:
        link.close()
        raise
    try:
        live = open_live_view(opts.foxglove, writer, opts.lockstep, "sitl", progress)
    except BaseException:
        link.close()
        if writer is not None:
            writer.close()
        raise
    sink = live.sink if live else writer
    rec = Recorder(sink, opts.lockstep) if sink is not None else None
    grader = truth_grader(scenario)
    tap = join_taps(rec, grader, status_line(None if opts.quiet else status))
    board = BoardCore(vehicle, scenario, opts.lockstep, time.monotonic(), opts.duration_s,
                      codec=MavlinkCodec(*BOARD, signing=signing, peer=COMPANION, datagrams=link.datagrams), tap=tap)
    addr = link.local_address if isinstance(link, UdpTransport) else None
    where = f"{addr[0]}:{addr[1]}" if addr else opts.listen
    interrupted = False
    try:
        if opts.ready_file:
            Path(opts.ready_file).write_text(f"{where}\n")
        progress(f"scenario {scenario.name}, {'lockstep' if opts.lockstep else 'real time'}, listening on {where}")
        run(idle_link(link, sink), board, raw_tap=rec.raw if rec else None,
            spin_s=LOCKSTEP_SPIN_S if opts.lockstep else 0.0,
            wake_early_s=0.0 if opts.lockstep else REAL_TIME_WAKE_EARLY_S)
    except KeyboardInterrupt:
        interrupted = True
        board.finish(time.monotonic(), True, "interrupted")
    except LinkClosed as e:
        board.finish(time.monotonic(), True, f"link closed: {e}")
    except Exception as e:  # noqa: BLE001 - a bug ends the run with the motors stopped, reported
        board.finish(time.monotonic(), True, f"internal error: {type(e).__name__}: {e}")
        with contextlib.suppress(OSError, LinkClosed):
            for data in board.outbox:
                link.send(data)
    finally:
        link.close()
        if live is not None:
            live.close()
        if writer is not None:
            writer.close()
    summary = board_summary(board, grader, interrupted)
    # udpin drops datagrams from any address but the companion's before the codec sees them.
    if isinstance(link, UdpTransport):
        summary["link"]["dropped_foreign"] = link.dropped_foreign
    if writer is not None:
        summary["log"] = str(writer.path)
    return summary
