"""``fcstack board --qemu``: the board firmware on an emulated Cortex-M4 (QEMU's ``mps2-an386``).

QEMU runs the Cortex-M4F build; its UART0 (the companion's) and UART1 (the plant's) are Unix sockets
this process accepts. UART0 is relayed to a new pseudo-terminal through the same paced, faulty line
model as ``board --pty`` (``PacedLink``), so ``fcstack fly --connect /dev/pts/N,921600`` flies it; UART1
carries the plant-in-the-loop framing (``firmware/hil.h``) to ``PlantSide``, which runs the bundled
plant as the navigation unit and the motors, in real time or lockstep.

Timing: in lockstep QEMU counts instructions (``-icount shift=0``: 1 ns of emulated time each), so the
firmware's SysTick-based cycle figures measure instructions (40 per count at the 25 MHz SysTick);
wall-clock rules in lockstep are the coarse 100 ms and 2 s ones, which that clock serves. In real time
QEMU's clock is the host's, so the 200 ms watchdog is true to wall time and the cycle figures are host
time of the emulation, not the work of a real part.
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import select
import shutil
import socket
import struct
import subprocess
import tempfile
import termios
import time
from collections import deque
from pathlib import Path

from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from firmware_bridge.firmware_build import MACHINE, FirmwareError, build_firmware
from firmware_bridge.paced_link import PacedLink
from firmware_bridge.plant_link import PlantSide
from sitl.board import EVENTS_KEPT

QEMU = "qemu-system-arm"
ICOUNT_SHIFT = 0  # 2**0 ns of emulated time per instruction
CONNECT_TIMEOUT_S = 20.0
DRAIN_S = 0.5  # after the run: the last heartbeat and the firmware's final report
_RECV = 65536


class QemuError(RuntimeError):
    """The emulator could not be started, or stopped under the run."""


def qemu_command(elf: Path | str, companion_sock: Path, plant_sock: Path, icount: bool) -> list[str]:
    cmd = [QEMU, "-machine", MACHINE, "-nographic", "-monitor", "none", "-nodefaults", "-kernel", str(elf),
           "-chardev", f"socket,id=companion,path={companion_sock}",
           "-chardev", f"socket,id=plant,path={plant_sock}",
           "-serial", "chardev:companion", "-serial", "chardev:plant"]
    if icount:
        cmd += ["-icount", f"shift={ICOUNT_SHIFT},sleep=on"]
    return cmd


class EmulatedBoard:
    """``qemu-system-arm`` running ``elf``; ``companion`` and ``plant`` are its UART0 and UART1."""

    def __init__(self, elf: Path | str, icount: bool) -> None:
        if shutil.which(QEMU) is None:
            raise QemuError(f"{QEMU} not found on PATH: install the Debian package qemu-system-arm")
        if not Path(elf).is_file():
            raise QemuError(f"{elf}: no such firmware file")
        self.icount = icount
        self._dir = tempfile.TemporaryDirectory(prefix="fcstack-qemu-")
        d = Path(self._dir.name)
        listeners = []
        self.proc = None
        try:
            for name in ("companion", "plant"):
                s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                s.bind(str(d / f"{name}.sock"))
                s.listen(1)
                s.settimeout(0.2)
                listeners.append(s)
            self.log_path = d / "qemu.log"
            with open(self.log_path, "wb") as log:
                self.proc = subprocess.Popen(qemu_command(elf, d / "companion.sock", d / "plant.sock", icount),
                                             stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
            self.companion, self.plant = (self._accept(s) for s in listeners)
        except BaseException:
            self.close()
            raise
        finally:
            for s in listeners:
                s.close()

    def _accept(self, listener: socket.socket) -> socket.socket:
        end = time.monotonic() + CONNECT_TIMEOUT_S
        while True:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                if self.proc.poll() is not None:
                    raise QemuError(f"{QEMU} exited ({self.proc.returncode}): {self.log_tail()}") from None
                if time.monotonic() > end:
                    raise QemuError(f"{QEMU} did not connect its UARTs within {CONNECT_TIMEOUT_S:g} s") from None
                continue
            conn.setblocking(True)
            return conn

    def log_tail(self) -> str:
        try:
            return " | ".join(self.log_path.read_text(errors="replace").strip().splitlines()[-5:])
        except OSError:
            return ""

    def close(self) -> None:
        for name in ("companion", "plant"):
            s = getattr(self, name, None)
            if s is not None:
                with contextlib.suppress(OSError):
                    s.close()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._dir.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Relay:
    """Moves bytes between the line (companion), the firmware's UARTs and the plant until the run ends."""

    def __init__(self, link: PacedLink, board: EmulatedBoard, plant: PlantSide, raw_tap=None,
                 clock=time.monotonic, signing=None) -> None:
        self.link, self.board, self.plant, self.raw_tap, self.clock = link, board, plant, raw_tap, clock
        # A reader of the firmware's own messages (DEBUG_VECT timing, STATUSTEXT) on their way out.
        self.watch = MavlinkCodec(*COMPANION, signing=signing, peer=BOARD)
        self.debug: dict[str, dict] = {}
        # (host time, firmware time in ms), once a second: the first and the newest
        self.clock_pairs: list[tuple[float, int]] = []
        self.statustext: deque[str] = deque(maxlen=EVENTS_KEPT)
        self.last_up_s: float | None = None  # when QEMU had taken the companion's last bytes off the socket
        self.stop_s: float | None = None  # when the firmware's disarm reached the plant
        self.up_unread = 0  # > 0 while QEMU's UART0 has not taken everything handed to its socket

    def _up_backlog(self) -> int:
        """What QEMU has not read yet from the companion's socket (the emulated UART is slow); 0 when
        it has read everything (the kernel counts the queue's memory, not its bytes)."""
        raw = fcntl.ioctl(self.board.companion.fileno(), termios.TIOCOUTQ, b"\0\0\0\0")
        return struct.unpack("i", raw)[0]

    def _to_plant(self) -> None:
        if self.plant.outbox:
            self.board.plant.sendall(b"".join(self.plant.outbox))
            self.plant.outbox.clear()

    def _from_firmware(self, now: float) -> None:
        data = self.board.companion.recv(_RECV)
        if not data:
            raise QemuError("the emulated board closed its companion UART")
        self.link.send(data)
        if self.raw_tap is not None:
            self.raw_tap("tx", now, data)
        for msg in self.watch.feed(data):
            kind = msg.get_type()
            if kind == "DEBUG_VECT":
                self.debug[msg.name] = {"mean": msg.x, "max": msg.y, "n": msg.z}
                if msg.name == "rx_cyc":
                    self.clock_pairs[1:] = [(now, msg.time_usec // 1000)]
            elif kind == "STATUSTEXT":
                self.statustext.append(msg.text)

    def _from_plant_uart(self, now: float) -> None:
        data = self.board.plant.recv(_RECV)
        if not data:
            raise QemuError("the emulated board closed its plant UART")
        was_armed = self.plant.armed
        self.plant.receive(data, now)
        if was_armed and not self.plant.armed and self.stop_s is None:
            self.stop_s = now
        self._to_plant()

    def _pump(self, until_s: float) -> None:
        link, board, plant, clock = self.link, self.board, self.plant, self.clock
        fds = [link.fileno(), board.companion, board.plant]
        while True:
            now = clock()
            if now >= until_s:
                return
            due = plant.poll(now)
            self._to_plant()
            if plant.done and until_s == math.inf:
                return
            # While QEMU still holds companion bytes, look often: when it has taken the last one is the
            # moment the firmware got it (the watchdog's start, seen from here).
            wake = min(due, link.next_due_s(now), until_s, now + (0.0005 if self.up_unread else 0.05))
            ready, _, _ = select.select(fds, [], [], max(0.0, wake - now))
            now = clock()
            if board.companion in ready:
                self._from_firmware(now)
            if board.plant in ready:
                self._from_plant_uart(now)
            up = link.recv(0.0)
            if up:
                board.companion.sendall(up)
                if self.raw_tap is not None:
                    self.raw_tap("rx", now, up)
            if up or self.up_unread:
                self.up_unread = self._up_backlog()
                if self.up_unread == 0:
                    self.last_up_s = now

    def run(self) -> None:
        """Until the plant's run is over, then DRAIN_S more for the last messages each way."""
        self._to_plant()
        self._pump(math.inf)
        self._pump(self.clock() + DRAIN_S)
        self.link.drain(DRAIN_S)


def cycle_figures(status: dict, icount: bool) -> dict:
    """The firmware's own timing, from its final report, in its counter's units and converted."""
    hz = status.get("cycles_hz") or 0
    out = {"counter": ["host clock", "cmsdk timer0 at the cpu clock", "dwt cycle counter"][min(status.get("cycles_kind", 0), 2)], "counter_hz": hz,
           "emulated_time": "instructions (icount)" if icount else "host clock"}
    for name, key in (("per_frame", "frame"), ("per_command", "cmd")):
        n, mx, mean = (status.get(f"{key}_cycles_{s}", 0) for s in ("n", "max", "mean"))
        fig = {"n": n, "mean_counts": mean, "max_counts": mx,
               "mean_us": mean * 1e6 / hz if hz else math.nan, "max_us": mx * 1e6 / hz if hz else math.nan}
        if icount and hz:
            per = 1e9 / (2**ICOUNT_SHIFT) / hz  # instructions per count
            fig["mean_instructions"] = mean * per
            fig["max_instructions"] = mx * per
            fig["mean_us_at_180mhz_1_cpi"] = mean * per / 180.0
        out[name] = fig
    return out


def run_qemu_board(link: PacedLink, elf: Path | str, plant: PlantSide, raw_tap=None, on_ready=None,
                   signing=None) -> dict:
    """Boot ``elf`` in QEMU, fly ``plant`` through it until the run ends; the run's summary.

    ``on_ready()`` is called once the emulator is up (before any byte is relayed). ``signing``: a
    ``MavlinkSigning`` with the key ``plant`` gave the firmware, to read its signed messages.
    """
    icount = plant.lockstep
    with EmulatedBoard(elf, icount) as board:
        if on_ready is not None:
            on_ready()
        relay = Relay(link, board, plant, raw_tap, signing=signing)
        try:
            relay.run()
        except KeyboardInterrupt:
            plant.finish(time.monotonic(), True, "interrupted")
        except OSError as exc:
            plant.finish(time.monotonic(), True, f"the emulated board's UART failed: {exc}")
        except QemuError as exc:
            plant.finish(time.monotonic(), True, f"{exc}: {board.log_tail()}")
    st = plant.status
    summary = {
        "mode": "lockstep" if plant.lockstep else "real time",
        "board": f"firmware on QEMU {MACHINE} (Cortex-M4F)",
        "firmware": str(elf),
        "scenario": plant.scenario.name,
        "sim_time_s": plant.world.t_s,
        "ok": not plant.failed,
        "reason": plant.reason,
        "samples_sent": st.get("samples_sent", 0),
        "resends": st.get("resends", 0),
        "commands_applied": st.get("commands_applied", 0),
        "commands_rejected": {k[len("reject_"):]: v for k, v in st.items() if k.startswith("reject_")},
        "commands_stale": st.get("commands_stale", 0),
        "commands_while_disarmed": st.get("commands_while_disarmed", 0),
        "late_periods": plant.stats.late_periods,
        "link": {"frames": st.get("frames", 0), "parse_errors": st.get("parse_errors", 0),
                 "wrong_source": st.get("wrong_source", 0), "mavlink1_rejected": st.get("mavlink1_rejected", 0),
                 "signed_unexpected": st.get("signed_unexpected", 0)},
        "commands_misaddressed": st.get("misaddressed", 0),
        "commands_bad_param": st.get("arm_refused", 0),
        "companions": st.get("companions", 0),
        "firmware_status": st,
        "cycles": cycle_figures(st, icount),
        "debug_vect": relay.debug,
        "statustext": list(relay.statustext),
        "events": list(plant.stats.events),
        "events_dropped": plant.stats.events_dropped,
    }
    pairs = relay.clock_pairs
    if len(pairs) >= 2 and pairs[-1][0] > pairs[0][0]:
        # Firmware seconds per host second: below 1 when the host starves the emulated CPU (QEMU then
        # loses SysTick interrupts, and the board's clock falls behind the wall).
        summary["firmware_clock_rate"] = (pairs[-1][1] - pairs[0][1]) / 1000.0 / (pairs[-1][0] - pairs[0][0])
    if relay.stop_s is not None and relay.last_up_s is not None:
        summary["stop_after_last_input_ms"] = (relay.stop_s - relay.last_up_s) * 1e3
    return summary


def build_or_find(elf: str | None, out_dir: Path) -> Path:
    """The given firmware ELF, or the Cortex-M4 build in ``out_dir`` (built or reused)."""
    if elf:
        if not os.path.isfile(elf):
            raise FirmwareError(f"--firmware {elf}: no such file")
        return Path(elf)
    return Path(build_firmware("m4", out_dir).binary)
