"""``fcstack board``: the board emulator on a pseudo-terminal (or a real serial port).

It is ``BoardCore`` (the board side of PROTOCOL.md in front of the simulated plant) behind a paced
serial line each way: what the board sends reaches the companion no faster than the baud rate allows,
queueing and all, and what the companion sends reaches the board the same way; both lines can flip
bits, drop bytes and stall. ``fcstack fly --connect DEVICE,BAUD`` flies against it exactly as against
a board on a UART. On a real port (``--port``) the hardware paces the bytes; the faults still apply.
With ``qemu`` the board is the firmware in C on an emulated Cortex-M4 instead (``board_qemu.py``).
"""

from __future__ import annotations

import contextlib
import time

from fcstack.app.board_common import (
    BoardOptions,
    Capture,
    announce,
    check_options,
    lines,
    raw_tap,
    with_line,
)
from fcstack.app.board_qemu import run_board_qemu
from fcstack.app.common import (
    Progress,
    board_summary,
    no_progress,
    open_flight_log,
    open_transport,
    signing_from_file,
    truth_grader,
)
from fcstack.app.realtime import apply_realtime, describe_realtime
from fcstack.config import load_scenario, load_vehicle
from fcstack.core.errors import InputError
from fcstack.core.taps import NO_TAP, FanOut
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.loop import run
from fcstack.runtime.record import Recorder
from fcstack.transport import LinkClosed, LinkError
from firmware_bridge.paced_link import PacedLink
from firmware_bridge.pty_link import PtyLink
from sitl.board import BoardCore

__all__ = ["BoardOptions", "run_board"]

_DRAIN_S = 0.5  # time given to the final ACK/heartbeat to cross the line at the end


def run_board(args: BoardOptions, progress: Progress = no_progress) -> dict:
    """Serve the board on a pty or port until the run ends; its summary."""
    check_options(args)
    realtime = apply_realtime(args.realtime_priority, args.cpu)
    if realtime:
        progress(f"real-time scheduling: {describe_realtime(realtime)}")
    if args.qemu:
        return run_board_qemu(args, progress)
    vehicle, scenario = load_vehicle(args.vehicle), load_scenario(args.scenario)
    signing = signing_from_file(args.signing_key)
    down, up = lines(args, paced=args.port is None)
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
        capture = Capture(args.capture_rx, start_s) if args.capture_rx else None
        writer = open_flight_log(args.log, args.no_log, "board", {"scenario": scenario.name, "lockstep": args.lockstep, "device": device,
                                      "baud": args.baud, "bit_error_rate": args.bit_error_rate,
                                      "drop_rate": args.drop_rate, "stall_ms": args.stall_ms, "seed": args.seed,
                                      "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz},
                      {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text}, args.lockstep,
                      args.log_raw)
    except BaseException:
        link.close()
        if capture is not None:
            capture.close()
        raise
    rec = Recorder(writer, args.lockstep) if writer is not None else None
    grader = truth_grader(scenario)
    taps = [t for t in (rec, grader) if t is not None]
    board = BoardCore(vehicle, scenario, args.lockstep, time.monotonic(), args.duration_s,
                      codec=MavlinkCodec(*BOARD, signing=signing, peer=COMPANION, datagrams=link.datagrams), tap=FanOut(*taps) if taps else NO_TAP)
    interrupted = False
    try:
        announce(args, device, f"scenario {scenario.name}", progress)
        run(link, board, raw_tap=raw_tap(rec, capture))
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
    summary = board_summary(board, grader, interrupted)
    return with_line(summary, link, device, writer)
