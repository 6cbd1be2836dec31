"""``fcstack board --qemu``: the board firmware (C) on QEMU's emulated Cortex-M4 instead of the Python board.

The options, the pty, the lines and the summary are ``board --pty``'s (``board_common``); the emulator,
the relay and the plant on the firmware's second UART are ``firmware_bridge.qemu_board``'s. The plant
reports to the same taps as ``BoardCore``: the flight log and the tracking grader.
"""

from __future__ import annotations

import contextlib
import time

from fcstack.app.board_common import BoardOptions, Capture, announce, lines, raw_tap, with_line
from fcstack.app.common import Progress, no_progress, open_flight_log, signing_from_file, truth_grader
from fcstack.config import load_scenario, load_vehicle
from fcstack.config.signing_key import load_key
from fcstack.core.errors import InputError
from fcstack.core.taps import NO_TAP, FanOut
from fcstack.runtime.record import Recorder
from fcstack.transport import LinkError
from firmware_bridge.firmware_build import FirmwareError, default_build_dir
from firmware_bridge.paced_link import PacedLink
from firmware_bridge.plant_link import PlantSide
from firmware_bridge.pty_link import PtyLink
from firmware_bridge.qemu_board import QemuError, build_or_find, run_qemu_board


def run_board_qemu(args: BoardOptions, progress: Progress = no_progress) -> dict:
    """Boot the firmware on QEMU, serve its companion UART on a new pty until the run ends; its summary."""
    signing = signing_from_file(args.signing_key)  # one-line error for a bad key file
    key = load_key(args.signing_key) if signing is not None else None
    vehicle, scenario = load_vehicle(args.vehicle), load_scenario(args.scenario)
    try:
        elf = build_or_find(args.firmware, default_build_dir())
    except FirmwareError as e:
        raise InputError(str(e)) from None
    down, up = lines(args, paced=True)
    try:
        wire = PtyLink()
    except LinkError as e:
        raise InputError(str(e)) from None
    device = wire.device
    link = PacedLink(wire, down, up, args.baud, stall_every_s=args.stall_every_s if args.stall_ms > 0 else None)
    capture = writer = None
    grader = truth_grader(scenario)
    try:
        capture = Capture(args.capture_rx, time.monotonic()) if args.capture_rx else None
        writer = open_flight_log(args.log, args.no_log, "board",
                                 {"board": "qemu", "firmware": str(elf), "scenario": scenario.name,
                                  "lockstep": args.lockstep, "device": device, "baud": args.baud,
                                  "bit_error_rate": args.bit_error_rate, "drop_rate": args.drop_rate,
                                  "stall_ms": args.stall_ms, "seed": args.seed,
                                  "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz},
                                 {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text},
                                 args.lockstep, args.log_raw)
        rec = Recorder(writer, args.lockstep) if writer is not None else None
        taps = [t for t in (rec, grader) if t is not None]

        def on_ready() -> None:
            announce(args, device, f"firmware {elf} on QEMU, scenario {scenario.name}", progress)

        plant = PlantSide(vehicle, scenario, args.lockstep, time.monotonic(), args.duration_s, signing_key=key,
                          unix_time_s=time.time(), tap=FanOut(*taps) if taps else NO_TAP)
        try:
            summary = run_qemu_board(link, elf, plant, raw_tap(rec, capture), on_ready, signing)
        except QemuError as e:
            raise InputError(str(e)) from None
    finally:
        link.close()
        if capture is not None:
            capture.close()
        if writer is not None:
            with contextlib.suppress(Exception):
                writer.close()
    if grader is not None and grader.summary() is not None:
        summary["truth"] = grader.summary()
    return with_line(summary, link, device, writer)
