"""``fcstack board``: the board emulator on a pseudo-terminal (or a real serial port).

It is ``BoardCore`` (the board side of PROTOCOL.md in front of the simulated plant) behind a paced
serial line each way: what the board sends reaches the companion no faster than the baud rate allows,
queueing and all, and what the companion sends reaches the board the same way; both lines can flip
bits, drop bytes and stall. ``fcstack fly --connect DEVICE,BAUD`` flies against it exactly as against
a board on a UART. On a real port (``--port``) the hardware paces the bytes; the faults still apply.
"""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from firmware_bridge.contract import SERIAL_BAUD
from firmware_bridge.line import LineError, SerialLine
from firmware_bridge.paced_link import PacedLink
from firmware_bridge.pty_link import PtyLink
from fcstack.cli import UsageError
from fcstack.link.codec import BOARD, COMPANION, MavlinkCodec
from fcstack.link.errors import LinkClosed, LinkError
from fcstack.params import load_scenario, load_vehicle
from fcstack.runtime.flight import open_flight_log, open_transport, report, signing_from_args
from fcstack.runtime.loop import run
from sitl.board import BoardCore

# In front of real hardware the lines only inject faults: they release every byte at once.
_UNPACED_BAUD = 10**12
_DRAIN_S = 0.5  # time given to the final ACK/heartbeat to cross the line at the end


def add_parser(sub, add_config, add_log) -> None:
    p = sub.add_parser("board", help="board emulator on a pty or serial port",
                       description="The bundled plant as a flight-controller board on a serial line: a new "
                       "pseudo-terminal (default) or a real port. Both directions go through a model of a UART "
                       "at the baud rate (bytes queue beyond baud/10 bytes per second) with optional bit errors, "
                       "byte drops and stalls. Connect with `fcstack fly --connect DEVICE,BAUD`.")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--pty", action="store_true",
                       help="open a new pseudo-terminal and print its device path (the default)")
    where.add_argument("--port", metavar="DEVICE", help="serve a real serial port instead (the hardware paces)")
    where.add_argument("--qemu", action="store_true",
                       help="run the board firmware (C, Cortex-M4F) on QEMU's mps2-an386 instead of the Python "
                       "board, with the plant on its second UART; the companion's pty as with --pty")
    p.add_argument("--firmware", metavar="ELF", help="with --qemu: the firmware to boot (default: build it, as "
                   "`fcstack firmware build` does, into a per-user cache)")
    p.add_argument("--baud", type=int, default=SERIAL_BAUD, help="line rate, 8N1 (default: %(default)s)")
    p.add_argument("--lockstep", action="store_true",
                   help="advance the physics only when the answer to each sample arrives")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds to run (default: the scenario's)")
    p.add_argument("--bit-error-rate", type=float, default=0.0, metavar="X",
                   help="probability that each bit is flipped, both directions (default: 0)")
    p.add_argument("--drop-rate", type=float, default=0.0, metavar="X",
                   help="probability that each byte is lost, both directions (default: 0)")
    p.add_argument("--stall-ms", type=float, default=0.0, metavar="MS",
                   help="hold both lines for MS at every --stall-every (default: 0, no stalls)")
    p.add_argument("--stall-every", type=float, default=1.0, metavar="S",
                   help="wall-clock interval between stalls (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the fault draws (default: 0)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--signing-key", metavar="FILE", help="32-byte MAVLink 2 signing key (raw or 64 hex digits)")
    p.add_argument("--ready-file", metavar="FILE", help="write the device path here once serving")
    p.add_argument("--capture-rx", metavar="FILE",
                   help="write the bytes that reached the board (after the line's faults) as `T_MS HEX` lines, "
                   "the input format of the C reference")
    add_config(p)
    add_log(p)


def _check_args(args) -> None:
    if args.baud <= 0:
        raise UsageError(f"--baud {args.baud}: must be positive")
    if args.duration is not None and not args.duration > 0:
        raise UsageError("--duration must be > 0")
    for flag, p in (("--bit-error-rate", args.bit_error_rate), ("--drop-rate", args.drop_rate)):
        if not 0.0 <= p < 1.0:
            raise UsageError(f"{flag} {p:g}: must be in [0, 1)")
    if not args.stall_ms >= 0:
        raise UsageError("--stall-ms must be >= 0")
    if not args.stall_every > 0:
        raise UsageError("--stall-every must be > 0")


def _lines(args, paced: bool) -> tuple[SerialLine, SerialLine]:
    baud = args.baud if paced else _UNPACED_BAUD
    try:
        # Distinct seeds: the two directions' faults are independent draws.
        return tuple(SerialLine(baud, args.bit_error_rate, args.drop_rate, args.stall_ms, seed)
                     for seed in (2 * args.seed, 2 * args.seed + 1))
    except LineError as e:
        raise UsageError(str(e)) from None


class _Capture:
    """What reached the board, one ``T_MS HEX`` line per chunk (milliseconds since the start)."""

    def __init__(self, path: str, start_s: float) -> None:
        try:
            self.f = open(path, "w")  # noqa: SIM115 (lives for the run)
        except OSError as e:
            raise UsageError(f"--capture-rx {path}: {e.strerror or e}") from None
        self.start_s = start_s

    def rx(self, now_s: float, data: bytes) -> None:
        self.f.write(f"{int((now_s - self.start_s) * 1000.0)} {data.hex()}\n")

    def close(self) -> None:
        self.f.close()


def cmd_board(args) -> int:
    _check_args(args)
    if args.qemu or args.firmware:
        from firmware_bridge.qemu_cli import cmd_board_qemu

        return cmd_board_qemu(args)
    vehicle, scenario = load_vehicle(args.vehicle), load_scenario(args.scenario)
    signing = signing_from_args(args.signing_key)
    down, up = _lines(args, paced=args.port is None)
    if args.port is None:
        try:
            wire = PtyLink()
        except LinkError as e:
            raise UsageError(str(e)) from None
        device = wire.device
    else:
        wire = open_transport(f"{args.port},{args.baud}")
        device = args.port
    start_s = time.monotonic()
    link = PacedLink(wire, down, up, args.baud, stall_every_s=args.stall_every if args.stall_ms > 0 else None)
    capture = writer = None
    try:
        capture = _Capture(args.capture_rx, start_s) if args.capture_rx else None
        writer = open_flight_log(args, "board", {"scenario": scenario.name, "lockstep": args.lockstep, "device": device,
                                      "baud": args.baud, "bit_error_rate": args.bit_error_rate,
                                      "drop_rate": args.drop_rate, "stall_ms": args.stall_ms, "seed": args.seed,
                                      "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz},
                      {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text}, args.lockstep)
    except BaseException:
        link.close()
        if capture is not None:
            capture.close()
        raise
    rec = None
    if writer is not None:
        from fcstack.runtime.record import Recorder

        rec = Recorder(writer, args.lockstep)

    board = BoardCore(vehicle, scenario, args.lockstep, time.monotonic(), args.duration,
                      codec=MavlinkCodec(*BOARD, signing=signing, peer=COMPANION), tap=rec.tap if rec else None)
    try:
        announce(args, device, f"scenario {scenario.name}")
        run(link, board, raw_tap=raw_tap(rec, capture))
    except KeyboardInterrupt:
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
    return report(with_line(board.summary(), link, device, writer), args.json, "fcstack board summary")


def announce(args, device: str, what: str) -> None:
    """Write --ready-file and print how to connect, once the board serves ``device``."""
    if args.ready_file:
        try:
            Path(args.ready_file).write_text(f"{device}\n")
        except OSError as e:
            raise UsageError(f"--ready-file {args.ready_file}: {e.strerror or e}") from None
    print(f"fcstack board: {what}, {'lockstep' if args.lockstep else 'real time'}, {args.baud} baud on {device}; "
          f"connect with: fcstack fly --connect {device},{args.baud}", file=sys.stderr, flush=True)


def raw_tap(rec, capture):
    """The loop's raw-bytes tap into the flight log and the --capture-rx file (None: neither)."""
    if rec is None and capture is None:
        return None

    def tap(direction: str, now_s: float, data: bytes) -> None:
        if rec is not None:
            rec.raw(direction, now_s, data)
        if capture is not None and direction == "rx":
            capture.rx(now_s, data)

    return tap


def with_line(summary: dict, link: PacedLink, device: str, writer) -> dict:
    """``summary`` with the line's figures, the device and the log's path."""
    line = link.summary()
    summary["device"] = device
    summary["line"] = {k: v for k, v in line.items() if k not in ("down", "up")}
    summary["line_down"] = line["down"]
    summary["line_up"] = line["up"]
    if writer is not None:
        summary["log"] = str(writer.path)
    return summary
