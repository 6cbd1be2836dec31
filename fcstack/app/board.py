"""``fcstack board``: the board emulator on a pseudo-terminal (or a real serial port).

It is ``BoardCore`` (the board side of PROTOCOL.md in front of the simulated plant) behind a paced
serial line each way: what the board sends reaches the companion no faster than the baud rate allows,
queueing and all, and what the companion sends reaches the board the same way; both lines can flip
bits, drop bytes and stall. ``fcstack fly --connect DEVICE,BAUD`` flies against it exactly as against
a board on a UART. On a real port (``--port``) the hardware paces the bytes; the faults still apply.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path

from fcstack.app.common import (
    Progress,
    no_progress,
    open_flight_log,
    open_transport,
    signing_from_file,
    truth_grader,
)
from fcstack.app.realtime import apply_realtime
from fcstack.config import load_scenario, load_vehicle
from fcstack.core.errors import InputError
from fcstack.core.taps import NO_TAP, FanOut
from fcstack.core.wire import BOARD, COMPANION, SERIAL_BAUD
from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.loop import run
from fcstack.runtime.record import Recorder
from fcstack.transport import LinkClosed, LinkError
from firmware_bridge.line import LineError, SerialLine
from firmware_bridge.paced_link import PacedLink
from firmware_bridge.pty_link import PtyLink
from sitl.board import BoardCore

# In front of real hardware the lines only inject faults: they release every byte at once.
_UNPACED_BAUD = 10**12
_DRAIN_S = 0.5  # time given to the final ACK/heartbeat to cross the line at the end


@dataclass(frozen=True, slots=True)
class BoardOptions:
    port: str | None = None  # None: a new pseudo-terminal
    baud: int = SERIAL_BAUD
    lockstep: bool = False
    duration_s: float | None = None
    bit_error_rate: float = 0.0
    drop_rate: float = 0.0
    stall_ms: float = 0.0
    stall_every_s: float = 1.0
    seed: int = 0
    signing_key: str | None = None
    ready_file: str | None = None  # the device path is written here once serving
    capture_rx: str | None = None  # what reached the board, as `T_MS HEX` lines (the C reference's input)
    vehicle: str | None = None
    scenario: str | None = None
    log: str | None = None
    no_log: bool = False
    realtime_priority: int | None = None  # SCHED_FIFO priority, memory locked (None: normal scheduling)
    cpu: int | None = None  # pin to this core


def _check(args: BoardOptions) -> None:
    if args.baud <= 0:
        raise InputError(f"--baud {args.baud}: must be positive")
    if args.duration_s is not None and not args.duration_s > 0:
        raise InputError("--duration must be > 0")
    for flag, p in (("--bit-error-rate", args.bit_error_rate), ("--drop-rate", args.drop_rate)):
        if not 0.0 <= p < 1.0:
            raise InputError(f"{flag} {p:g}: must be in [0, 1)")
    if not args.stall_ms >= 0:
        raise InputError("--stall-ms must be >= 0")
    if not args.stall_every_s > 0:
        raise InputError("--stall-every must be > 0")


def _lines(args: BoardOptions, paced: bool) -> tuple[SerialLine, SerialLine]:
    baud = args.baud if paced else _UNPACED_BAUD
    try:
        # Distinct seeds: the two directions' faults are independent draws.
        return tuple(SerialLine(baud, args.bit_error_rate, args.drop_rate, args.stall_ms, seed)
                     for seed in (2 * args.seed, 2 * args.seed + 1))
    except LineError as e:
        raise InputError(str(e)) from None


class _Capture:
    """What reached the board, one ``T_MS HEX`` line per chunk (milliseconds since the start)."""

    def __init__(self, path: str, start_s: float) -> None:
        try:
            self.f = open(path, "w")  # noqa: SIM115 (lives for the run)
        except OSError as e:
            raise InputError(f"--capture-rx {path}: {e.strerror or e}") from None
        self.start_s = start_s

    def rx(self, now_s: float, data: bytes) -> None:
        self.f.write(f"{int((now_s - self.start_s) * 1000.0)} {data.hex()}\n")

    def close(self) -> None:
        self.f.close()


def run_board(args: BoardOptions, progress: Progress = no_progress) -> dict:
    """Serve the board on a pty or port until the run ends; its summary."""
    _check(args)
    vehicle, scenario = load_vehicle(args.vehicle), load_scenario(args.scenario)
    signing = signing_from_file(args.signing_key)
    realtime = apply_realtime(args.realtime_priority, args.cpu)
    if realtime:
        progress(f"real-time scheduling: {realtime}")
    down, up = _lines(args, paced=args.port is None)
    if args.port is None:
        try:
            wire = PtyLink()
        except LinkError as e:
            raise InputError(str(e)) from None
        device = wire.device
    else:
        wire = open_transport(f"{args.port},{args.baud}")
        device = args.port
    start_s = time.monotonic()
    link = PacedLink(wire, down, up, args.baud, stall_every_s=args.stall_every_s if args.stall_ms > 0 else None)
    capture = writer = None
    try:
        capture = _Capture(args.capture_rx, start_s) if args.capture_rx else None
        writer = open_flight_log(args.log, args.no_log, "board", {"scenario": scenario.name, "lockstep": args.lockstep, "device": device,
                                      "baud": args.baud, "bit_error_rate": args.bit_error_rate,
                                      "drop_rate": args.drop_rate, "stall_ms": args.stall_ms, "seed": args.seed,
                                      "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz},
                      {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text}, args.lockstep)
    except BaseException:
        link.close()
        if capture is not None:
            capture.close()
        raise
    rec = Recorder(writer, args.lockstep) if writer is not None else None
    grader = truth_grader(scenario)
    taps = [t for t in (rec, grader) if t is not None]

    def raw_tap(direction: str, now_s: float, data: bytes) -> None:
        if rec is not None:
            rec.raw(direction, now_s, data)
        if capture is not None and direction == "rx":
            capture.rx(now_s, data)

    interrupted = False
    board = BoardCore(vehicle, scenario, args.lockstep, time.monotonic(), args.duration_s,
                      codec=MavlinkCodec(*BOARD, signing=signing, peer=COMPANION, datagrams=link.datagrams), tap=FanOut(*taps) if taps else NO_TAP)
    try:
        if args.ready_file:
            try:
                Path(args.ready_file).write_text(f"{device}\n")
            except OSError as e:
                raise InputError(f"--ready-file {args.ready_file}: {e.strerror or e}") from None
        progress(f"scenario {scenario.name}, {'lockstep' if args.lockstep else 'real time'}, "
                 f"{args.baud} baud on {device}; connect with: fcstack fly --connect {device},{args.baud}")
        run(link, board, raw_tap=raw_tap if rec is not None or capture is not None else None)
    except KeyboardInterrupt:
        interrupted = True
        board.finish(time.monotonic(), True, "interrupted")
    except LinkClosed as e:
        board.finish(time.monotonic(), True, f"link closed: {e}")
    except LinkError as e:
        board.finish(time.monotonic(), True, f"link failed: {e}")
    finally:
        with contextlib.suppress(LinkError, OSError):  # the companion may be gone already
            for data in board.outbox:  # what a failure's finish queued (the disarmed heartbeat)
                link.send(data)
            board.outbox.clear()
            link.drain(_DRAIN_S)
        link.close()
        if capture is not None:
            capture.close()
        if writer is not None:
            writer.close()
    summary = board.summary()
    summary["interrupted"] = interrupted
    if grader is not None and grader.summary() is not None:
        summary["truth"] = grader.summary()
    line = link.summary()
    summary["device"] = device
    summary["line"] = {k: v for k, v in line.items() if k not in ("down", "up")}
    summary["line_down"] = line["down"]
    summary["line_up"] = line["up"]
    if writer is not None:
        summary["log"] = str(writer.path)
    return summary
