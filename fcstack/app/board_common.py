"""What both boards on a serial line share (the Python board, ``board.py``, and the firmware on QEMU,
``board_qemu.py``): the options, the two faulty lines, the capture of what reached the board, the
announcement once serving, the raw-bytes tap and the line's figures in the summary."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fcstack.app.common import Progress
from fcstack.core.errors import InputError
from fcstack.core.wire import SERIAL_BAUD
from fcstack.logs import FlightLogWriter
from fcstack.runtime.record import Recorder
from firmware_bridge.line import LineError, SerialLine
from firmware_bridge.paced_link import PacedLink

# In front of real hardware the lines only inject faults: they release every byte at once.
_UNPACED_BAUD = 10**12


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
    qemu: bool = False  # the board firmware on QEMU's emulated Cortex-M4 instead of the Python board
    firmware: str | None = None  # with qemu: the ELF to boot (None: build it into the per-user cache)
    log_raw: bool = False  # the 250 Hz stream's raw MAVLink frames in the log too


def check_options(args: BoardOptions) -> None:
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
    if args.firmware is not None and not args.qemu:
        raise InputError("--firmware needs --qemu")
    if args.qemu and args.port is not None:
        raise InputError("--qemu serves a new pseudo-terminal: it takes no --port")


def lines(args: BoardOptions, paced: bool) -> tuple[SerialLine, SerialLine]:
    """The line down (board to companion) and up, with the options' faults."""
    baud = args.baud if paced else _UNPACED_BAUD
    try:
        # Distinct seeds: the two directions' faults are independent draws.
        return tuple(SerialLine(baud, args.bit_error_rate, args.drop_rate, args.stall_ms, seed)
                     for seed in (2 * args.seed, 2 * args.seed + 1))
    except LineError as e:
        raise InputError(str(e)) from None


class Capture:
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


def announce(args: BoardOptions, device: str, what: str, progress: Progress) -> None:
    """Write the ready file and say how to connect, once the board serves ``device``."""
    if args.ready_file:
        try:
            Path(args.ready_file).write_text(f"{device}\n")
        except OSError as e:
            raise InputError(f"--ready-file {args.ready_file}: {e.strerror or e}") from None
    progress(f"{what}, {'lockstep' if args.lockstep else 'real time'}, {args.baud} baud on {device}; "
             f"connect with: fcstack fly --connect {device},{args.baud}")


def raw_tap(rec: Recorder | None, capture: Capture | None):
    """The loop's raw-bytes tap into the flight log and the capture file (None: neither)."""
    if rec is None and capture is None:
        return None

    def tap(direction: str, now_s: float, data: bytes) -> None:
        if rec is not None:
            rec.raw(direction, now_s, data)
        if capture is not None and direction == "rx":
            capture.rx(now_s, data)

    return tap


def with_line(summary: dict, link: PacedLink, device: str, writer: FlightLogWriter | None) -> dict:
    """``summary`` with the line's figures, the device and the log's path."""
    line = link.summary()
    summary["device"] = device
    summary["line"] = {k: v for k, v in line.items() if k not in ("down", "up")}
    summary["line_down"] = line["down"]
    summary["line_up"] = line["up"]
    if writer is not None:
        summary["log"] = str(writer.path)
    return summary
