"""Drive the host build of the board firmware (``hal_host.c``) step by step on a clock the caller sets.

``HostFirmware.step(t_ms, companion=..., plant=...)`` moves the firmware's clock to ``t_ms`` (its poll
runs), hands it the bytes, and returns what it wrote to each UART. With ``PlantSide`` on the plant UART
(``HostBoard``) it is the same board as ``sitl.board.BoardCore`` in front of the same ``World``, so a
test can fly both from one input and compare them.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from firmware_bridge.firmware_build import FirmwareError
from firmware_bridge.plant_link import NAV, PlantSide


class HostFirmware:
    def __init__(self, binary: Path | str) -> None:
        try:
            self.proc = subprocess.Popen([str(binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                         bufsize=1)
        except OSError as exc:
            raise FirmwareError(f"{binary}: {exc.strerror or exc}") from None

    def step(self, t_ms: int, companion: bytes = b"", plant: bytes = b"") -> tuple[bytes, bytes]:
        """(bytes to the companion, bytes to the plant) after the clock moved to ``t_ms`` and the input."""
        lines = []
        if companion:
            lines.append(f"{t_ms} C {companion.hex()}\n")
        if plant:
            lines.append(f"{t_ms} P {plant.hex()}\n")
        if not lines:
            lines.append(f"{t_ms}\n")
        out_c, out_p = bytearray(), bytearray()
        for line in lines:
            self.proc.stdin.write(line)
            self.proc.stdin.flush()
            while True:
                got = self.proc.stdout.readline()
                if not got:
                    raise FirmwareError(f"the host firmware exited ({self.proc.wait()})")
                if got == ".\n":
                    break
                port, data = got.split()
                (out_c if port == "C" else out_p).extend(bytes.fromhex(data))
        return bytes(out_c), bytes(out_p)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class HostBoard:
    """The host firmware with a ``PlantSide`` on its plant UART: companion bytes in, companion bytes out."""

    def __init__(self, firmware: HostFirmware, plant: PlantSide) -> None:
        self.fw, self.plant = firmware, plant
        # The plant's CONFIG (and SIGNING) first, as the emulated board gets them before it starts.
        first = [f for f in self.plant.outbox if f[2] != NAV]
        self.plant.outbox[:] = [f for f in self.plant.outbox if f[2] == NAV]
        self.fw.step(0, plant=b"".join(first))

    @property
    def done(self) -> bool:
        return self.plant.done

    def _settle(self, t_ms: int, now_s: float, to_companion: bytearray, plant_out: bytes) -> None:
        while plant_out:
            self.plant.receive(plant_out, now_s)
            frames = b"".join(self.plant.outbox)
            self.plant.outbox.clear()
            if not frames:
                return
            c, plant_out = self.fw.step(t_ms, plant=frames)
            to_companion += c

    def step(self, t_ms: int, now_s: float, companion: bytes = b"") -> bytes:
        out = bytearray()
        c, p = self.fw.step(t_ms)
        out += c
        self._settle(t_ms, now_s, out, p)
        self.plant.poll(now_s)
        frames = b"".join(self.plant.outbox)
        self.plant.outbox.clear()
        if frames:
            c, p = self.fw.step(t_ms, plant=frames)
            out += c
            self._settle(t_ms, now_s, out, p)
        if companion:
            c, p = self.fw.step(t_ms, companion=companion)
            out += c
            self._settle(t_ms, now_s, out, p)
        return bytes(out)
