"""``fcstack fly``: the companion stack flying one trajectory over MAVLink (arm, fly, disarm, summary)."""

from __future__ import annotations

import contextlib
import gc
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

from fcstack import __version__
from fcstack.app.common import (
    Progress,
    check_foxglove,
    idle_link,
    join_taps,
    no_progress,
    open_flight_log,
    open_live_view,
    open_transport,
    signing_from_file,
    status_line,
)
from fcstack.app.realtime import apply_realtime, describe_realtime
from fcstack.config import load_gains, load_trajectory, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.controller import Controller
from fcstack.core.errors import InputError
from fcstack.core.params import Vehicle
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.link.signing import MavlinkSigning
from fcstack.runtime.companion import Companion, FlightState
from fcstack.runtime.gcs import CompanionEvents, GcsLink, GroundStations
from fcstack.runtime.idle import IdleWork
from fcstack.runtime.live import LiveViewError
from fcstack.runtime.loop import LoopStats, run, timing_summary
from fcstack.runtime.record import Recorder
from fcstack.trajectory import make_reference
from fcstack.transport import LinkClosed, LinkError, Transport, UdpTransport, open_gcs_link
from fcstack.vehicle.autopilot import Autopilot
from fcstack.vehicle.geo import GeoOrigin
from fcstack.vehicle.groundlink import AUTOPILOT_CAPABILITIES, GroundLink
from fcstack.vehicle.params import AutopilotSettings
from firmware_bridge.contract import BudgetError
from firmware_bridge.serial_budget import serial_link_budget

DEFAULT_PORT = 14560
DEFAULT_GCS = "udpout:127.0.0.1:14550"  # where PX4 and ArduPilot SITL send to: QGroundControl's and MAVSDK's port
DEFAULT_ORIGIN_TEXT = "47.397742,8.545594,488.0"  # PX4 SITL's home (Zurich), for the ground station's map
GCS_FLUSH_PIECES = 2000  # after the flight: what is queued for the ground stations (the last events) goes out
LOCKSTEP_SPIN_S = 0.002  # see runtime.loop.run
STATUS_EVERY_S = 2.0


@dataclass(frozen=True, slots=True)
class FlyOptions:
    connect: str = f"udpout:127.0.0.1:{DEFAULT_PORT}"
    trajectory: str | None = None  # hover | spiral | a TOML file; None: hover when a duration is given, else
    # no scripted flight: wait disarmed for an operator (a ground station) until interrupted
    duration_s: float | None = None  # None: 100 s for the spiral, 20 s otherwise
    rate_hz: int = 250
    structure: str | None = None  # None: the gains file's
    lockstep: bool | None = None  # None: as the board's heartbeat says
    wait_s: float = 60.0
    signing_key: str | None = None
    vehicle: str | None = None
    gains: str | None = None
    log: str | None = None
    no_log: bool = False
    realtime_priority: int | None = None  # SCHED_FIFO priority, memory locked (None: normal scheduling)
    cpu: int | None = None  # pin to this core
    foxglove: str | None = None  # HOST:PORT: stream the flight live to Foxglove
    quiet: bool = False  # no status line
    gcs: tuple[str, ...] = (DEFAULT_GCS,)  # ground-station endpoints
    no_gcs: bool = False
    gcs_signing_key: str | None = None  # only signed frames on the ground-station links
    origin: str | None = None  # LAT,LON,ALT of the NED origin (None: DEFAULT_ORIGIN_TEXT)
    log_raw: bool = False  # the 250 Hz stream's raw MAVLink frames in the log too


def run_fly(opts: FlyOptions, progress: Progress = no_progress, status: Progress = no_progress) -> dict:
    """Everything ``fcstack fly`` does but printing the summary, which it returns. ``status``: where the
    status line goes during the flight, a few times a second (unless ``opts.quiet``)."""
    check_foxglove(opts.foxglove)
    vehicle, gains = load_vehicle(opts.vehicle), load_gains(opts.gains)
    operator = opts.trajectory is None and opts.duration_s is None
    trajectory = load_trajectory(opts.trajectory or "hover")
    if trajectory.kind == "pitch-sine":
        raise InputError("--trajectory: pitch-sine is attitude-only; fly needs a position trajectory")
    if opts.rate_hz <= 0 or 1000 % opts.rate_hz:
        raise InputError(f"--rate {opts.rate_hz}: the control period must be a whole number of milliseconds")
    duration = opts.duration_s if opts.duration_s is not None else (100.0 if trajectory.kind == "spiral" else 20.0)
    if not duration > 0:
        raise InputError("--duration must be > 0")
    if operator:
        duration = math.inf
    if opts.log and not opts.no_log and Path(opts.log).exists():
        raise InputError(f"--log {opts.log}: file exists; a flight log is never overwritten")
    signing = signing_from_file(opts.signing_key)
    origin = origin_from_text(opts.origin)
    gcs_endpoints = () if opts.no_gcs else opts.gcs
    signing_from_file(opts.gcs_signing_key)  # a bad key file is refused before anything opens
    try:
        budget = serial_link_budget(opts.connect, opts.rate_hz, signing is not None)
    except BudgetError as e:
        raise InputError(f"--connect {opts.connect} at --rate {opts.rate_hz} Hz: {e}") from None
    except LinkError as e:
        raise InputError(str(e)) from None
    controller = TlcController(vehicle, gains, opts.rate_hz, "position", structure=opts.structure)
    gcs = open_gcs_links(gcs_endpoints, opts.gcs_signing_key)
    try:
        link = open_transport(opts.connect)
        # After the link opened, so that a wrong port is the one line it says.
        realtime = apply_realtime(opts.realtime_priority, opts.cpu)
    except InputError:
        for _, t, _ in gcs:
            t.close()
        raise
    if realtime:
        progress(f"real-time scheduling: {describe_realtime(realtime)}")
    if budget is not None:
        progress(f"serial link budget: {budget.summary()}")
    for name, _, _ in gcs:
        progress(f"ground station link {name}: system 1, component 1")
    reference = None if operator else make_reference(trajectory)
    autopilot = make_autopilot(vehicle, gains, opts.rate_hz, origin, reference, duration)
    return fly(link, controller, reference, duration, vehicle, signing,
               {"vehicle.toml": vehicle.source_text, "gains.toml": gains.source_text},
               {"trajectory": "operator" if operator else trajectory.kind,
                "trajectory_params": json.dumps({} if operator else trajectory.params),
                "control_hz": opts.rate_hz, "structure": controller.structure, "mode": "position",
                "attitude_law": "quaternion", "duration_s": None if operator else duration,
                "origin": [origin.lat_deg, origin.lon_deg, origin.alt_m]},
               connect=opts.connect, lockstep=opts.lockstep, wait_s=opts.wait_s, log=opts.log,
               no_log=opts.no_log, log_raw=opts.log_raw, progress=progress, foxglove=opts.foxglove, status=None if opts.quiet else status,
               gcs=gcs, autopilot=autopilot)


def make_autopilot(vehicle: Vehicle, gains, rate_hz: int, origin: GeoOrigin, reference, duration_s: float) -> Autopilot:
    """The vehicle as ground stations see it; ``reference``: the scripted flight (None: an operator flies)."""
    return Autopilot(vehicle, gains, AutopilotSettings.for_vehicle(vehicle), rate_hz, origin, reference,
                     duration_s if reference is not None else 0.0)


def origin_from_text(text: str | None) -> GeoOrigin:
    """``--origin LAT,LON,ALT`` (degrees, degrees, metres above sea level; None: PX4 SITL's home); InputError
    naming the option and what is wrong."""
    text = text if text is not None else DEFAULT_ORIGIN_TEXT
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"--origin {text!r}: expected LAT,LON,ALT, three numbers (degrees, degrees, metres)") from None
    if not -90.0 < lat < 90.0:
        raise InputError(f"--origin {text!r}: latitude {lat:g} must be within -90..90 degrees (poles excluded)")
    if not -180.0 <= lon <= 180.0:
        raise InputError(f"--origin {text!r}: longitude {lon:g} must be within -180..180 degrees")
    if not -500.0 <= alt <= 10000.0:
        raise InputError(f"--origin {text!r}: altitude {alt:g} m must be within -500..10000 m above sea level")
    return GeoOrigin(lat, lon, alt)


def open_gcs_links(endpoints, key_file: str | None) -> list[tuple[str, Transport, MavlinkSigning | None]]:
    """Open every ``--gcs`` endpoint (each with its own signing state when a key is given); InputError on
    the first that cannot open, after closing those already open."""
    links: list = []
    if len(set(endpoints)) != len(endpoints):
        raise InputError(f"--gcs: an endpoint is given twice ({', '.join(endpoints)})")
    for conn in endpoints:
        try:
            links.append((conn, open_gcs_link(conn), signing_from_file(key_file)))
        except LinkError as e:
            for _, t, _ in links:
                t.close()
            raise InputError(f"--gcs {e}") from None
    return links


def ground_stations(autopilot: Autopilot, gcs: list, now_s: float) -> tuple[GroundStations, CompanionEvents]:
    """The flight's ground-station links, serving ``autopilot``: (stations, the tap of the companion's events)."""
    events = CompanionEvents(autopilot)
    links = [GcsLink(name, t, GroundLink(autopilot, autopilot.status, now_s, capabilities=AUTOPILOT_CAPABILITIES,
                                         version=__version__), signing)
             for name, t, signing in gcs]
    return GroundStations(links, autopilot, time.monotonic, texts=events.texts), events


def fly(link: Transport, controller: Controller, reference, duration_s: float, vehicle: Vehicle,
        signing: MavlinkSigning | None, attachments: dict, config: dict, *, connect: str, lockstep: bool | None,
        wait_s: float, log: str | None, no_log: bool, log_raw: bool = False, progress: Progress = no_progress,
        foxglove: str | None = None, status: Progress | None = None, gcs: list | None = None,
        autopilot: Autopilot | None = None, stats: LoopStats | None = None) -> dict:
    """Fly ``reference`` over an open ``link`` until done; the summary. Closes the link (and the ``gcs`` links).

    ``foxglove``: a live view's address; ``status``: where the status line goes (None: no status line);
    ``autopilot``: the vehicle as ground stations see it (``make_autopilot``; None: the scripted flight
    alone, no ground station); ``gcs``: open ground-station links, (name, transport, signing) each;
    ``log_raw``: the 250 Hz stream's raw MAVLink frames in the log too; ``stats``: where the loop keeps its
    latencies and intervals (a caller's own, to read the samples afterwards; the summary has their statistics)."""
    codec = MavlinkCodec(*COMPANION, signing=signing, peer=BOARD, datagrams=link.datagrams)
    comp = Companion(controller, reference, duration_s, time.monotonic(), vehicle.omega_max_rad_s, codec,
                     lockstep=lockstep, nav_limits=vehicle.nav_limits, autopilot=autopilot)
    stations = view = None
    if gcs and autopilot is not None:
        stations, view = ground_stations(autopilot, gcs, time.monotonic())
        comp.tap = view  # the board's arrival is already an event for them
    wait_link = IdleWork(link, stations.work, wake=stations.wake) if stations else link
    stats = stats if stats is not None else LoopStats()
    writer = rec = live = None
    interrupted = False
    t_start = time.monotonic()
    next_status = t_start + STATUS_EVERY_S
    try:
        # Phase 1: wait for the board, with a visible status line.
        while not comp.board_seen and not comp.done:
            now = time.monotonic()
            comp.poll(now)
            for d in comp.outbox:
                link.send(d)
            comp.outbox.clear()
            data = wait_link.recv(0.1)
            if data:
                comp.receive(data, time.monotonic())
            now = time.monotonic()
            if not comp.board_seen and now >= next_status:
                progress(f"waiting for the board's heartbeat on {connect} ({now - t_start:.0f} s)")
                next_status = now + STATUS_EVERY_S
            if not comp.board_seen and now - t_start > wait_s:
                comp.fail(now, f"no board heartbeat on {connect} within {wait_s:g} s")
        if not comp.done:
            progress(f"board found ({'lockstep' if comp.lockstep else 'real time'}); "
                     + ("waiting for an operator on the ground-station links" if comp.operator else "arming"))
            # The log is opened once the mode is known: its time base depends on it.
            writer = open_flight_log(log, no_log, "fly", config, attachments, comp.lockstep, log_raw)
            live = open_live_view(foxglove, writer, comp.lockstep, "fly", progress)
            sink = live.sink if live else writer
            if sink is not None:
                rec = Recorder(sink, comp.lockstep, controller, codec)
            comp.tap = join_taps(rec, status_line(status, controller), view)
            if stations is not None:
                stations.set_log_event(rec.event if rec else None)
            run(idle_link(link, sink, stations), comp, raw_tap=rec.raw if rec else None, stats=stats,
                spin_s=LOCKSTEP_SPIN_S if comp.lockstep else 0.0)
    except LiveViewError:  # the server could not start, before the arm: bad input, not a failed flight
        raise
    except KeyboardInterrupt:
        interrupted = True
        comp.abort(time.monotonic(), "interrupted")
        _drain(link, comp)
    except LinkClosed as e:
        comp.fail(time.monotonic(), f"link lost: {e}: treated as navigation loss")
    except LinkError as e:
        comp.fail(time.monotonic(), f"link failed: {e}: treated as navigation loss")
    except Exception as e:  # noqa: BLE001 - a bug must never leave the motors running: disarm, then report it
        comp.abort(time.monotonic(), f"internal error: {type(e).__name__}: {e}; motor commands stopped, disarm sent")
        _drain(link, comp)
        _drain(link, comp)
    finally:
        # The loop froze everything alive at start-up out of the collector's reach; give it back, so that
        # the setpoint generator's extension objects are freed before the interpreter's teardown checks for
        # leaks (and says so on stderr). It costs the exit a full collection, which the board side spares.
        gc.unfreeze()
        link.close()
        if stations is not None:
            _flush_ground_stations(stations)
        if rec is not None:
            rec.link(time.monotonic(), comp.codec.counters.as_dict())
        if live is not None:
            live.close()
        if writer is not None:
            writer.close()
    out = comp.summary()
    out["interrupted"] = interrupted
    if isinstance(link, UdpTransport):  # datagrams from any address but the board's, dropped unread
        out["link"]["dropped_foreign"] = link.dropped_foreign
    out.update(timing_summary(stats, None if comp.lockstep else controller.dt))
    if writer is not None:
        out["log"] = str(writer.path)
    if stations is not None:
        out["gcs"] = stations.summary()
    return out


def _flush_ground_stations(stations: GroundStations) -> None:
    """Send what waits for the ground stations (the flight's last events), bounded, then close their links."""
    with contextlib.suppress(LinkError, OSError):
        for _ in range(GCS_FLUSH_PIECES):
            if not stations.work():
                break
    stations.close()


def _drain(link: Transport, comp: Companion) -> None:
    """Send what the companion queued on its way out (the disarm), best effort; a second call sends the
    disarm again, should the first copy be lost."""
    if not comp.outbox and comp.state is FlightState.DISARMING:
        comp.outbox.append(comp.codec.command_long_arm(False, *BOARD))
    with contextlib.suppress(LinkError, OSError):
        for d in comp.outbox:
            link.send(d)
    comp.outbox.clear()
