"""``fcstack board --qemu``: options to the emulated board (see ``qemu_board``), the pty, the log, the summary."""

from __future__ import annotations

import contextlib
import time

from firmware_bridge.emulator import _Capture, _lines, announce, raw_tap, with_line
from firmware_bridge.firmware_build import FirmwareError, default_build_dir
from firmware_bridge.paced_link import PacedLink
from firmware_bridge.plant_link import PlantSide
from firmware_bridge.pty_link import PtyLink
from firmware_bridge.qemu_board import QemuError, build_or_find, run_qemu_board
from fcstack.cli import UsageError
from fcstack.link.errors import LinkError
from fcstack.link.signing import load_key
from fcstack.params import load_scenario, load_vehicle
from fcstack.runtime.flight import open_flight_log, report, signing_from_args


def cmd_board_qemu(args) -> int:
    if not args.qemu:
        raise UsageError("--firmware needs --qemu")
    signing = signing_from_args(args.signing_key)  # one-line error for a bad key file
    key = load_key(args.signing_key) if signing is not None else None
    vehicle, scenario = load_vehicle(args.vehicle), load_scenario(args.scenario)
    try:
        elf = build_or_find(args.firmware, default_build_dir())
    except FirmwareError as e:
        raise UsageError(str(e)) from None
    down, up = _lines(args, paced=True)
    try:
        wire = PtyLink()
    except LinkError as e:
        raise UsageError(str(e)) from None
    device = wire.device
    link = PacedLink(wire, down, up, args.baud, stall_every_s=args.stall_every if args.stall_ms > 0 else None)
    capture = writer = rec = None
    try:
        capture = _Capture(args.capture_rx, time.monotonic()) if args.capture_rx else None
        writer = open_flight_log(args, "board", {"board": "qemu", "firmware": str(elf), "scenario": scenario.name,
                                                 "lockstep": args.lockstep, "device": device, "baud": args.baud,
                                                 "bit_error_rate": args.bit_error_rate, "drop_rate": args.drop_rate,
                                                 "stall_ms": args.stall_ms, "seed": args.seed},
                                 {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text},
                                 args.lockstep)
        if writer is not None:
            from fcstack.runtime.record import Recorder

            rec = Recorder(writer, args.lockstep)

        def on_ready() -> None:
            announce(args, device, f"firmware {elf} on QEMU, scenario {scenario.name}")

        plant = PlantSide(vehicle, scenario, args.lockstep, time.monotonic(), args.duration, signing_key=key,
                          unix_time_s=time.time())
        start_s = time.monotonic()
        try:
            summary = run_qemu_board(link, elf, plant, raw_tap(rec, capture), on_ready, signing)
        except QemuError as e:
            raise UsageError(str(e)) from None
        if rec is not None:
            for e in summary["events"]:
                rec.tap("event", start_s + e["t_wall_s"], e)
    finally:
        link.close()
        if capture is not None:
            capture.close()
        if writer is not None:
            with contextlib.suppress(Exception):
                writer.close()
    return report(with_line(summary, link, device, writer), args.json, "fcstack board --qemu summary")
