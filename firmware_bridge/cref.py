"""Build and drive the host-compiled C reference of the board's receive path: the firmware's own
``firmware_bridge/firmware/board_rx.c`` behind a line-based harness (``harness.c``).

The MAVLink C headers are generated on the spot by pymavlink's mavgen from the installed ``common.xml``,
so the reference always matches the dialect the stack packs with; nothing generated is kept in the tree.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import pymavlink

from fcstack.core.wire import COMMAND_WATCHDOG_MS, DEFAULT_OMEGA_MAX_RAD_S
from fcstack.link.command import CommandRejection

# The C reference's names for the contract's rejections.
C_REASONS = {"mask": CommandRejection.BAD_ACTIVE_MASK, "nonfinite": CommandRejection.NON_FINITE,
             "negative": CommandRejection.NEGATIVE, "above_max": CommandRejection.ABOVE_MAX}

SOURCES = ("board_rx.c", "harness.c")
HEADERS = ("board_rx.h", "mavlink_port.h")
BINARY_NAME = "board_rx_ref"
# The generated headers trip -Wpedantic and -Waddress-of-packed-member; -isystem keeps the strict flags
# for the board's own code only.
CFLAGS = (
    "-std=c99",
    "-O2",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-Wdouble-promotion",
    "-Wconversion",
    "-Wshadow",
)


class CrefError(RuntimeError):
    """The C reference could not be generated, built or run."""


@dataclass(frozen=True, slots=True)
class CrefLine:
    """One line of the reference's output; which fields are set depends on ``kind``.

    kinds: cmd (t_ms, time_usec, omega_rad_s), arm/disarm/watchdog (t_ms), reject (t_ms, reason),
    counters (counters), state (armed, omega_rad_s).
    """

    kind: str
    t_ms: int | None = None
    time_usec: int | None = None
    omega_rad_s: tuple[float, float, float, float] | None = None
    reason: str | None = None
    counters: dict[str, int] | None = None
    armed: bool | None = None


def common_xml() -> Path:
    """The common dialect definition shipped inside the installed pymavlink."""
    path = Path(pymavlink.__file__).parent / "dialects" / "v20" / "common.xml"
    if not path.is_file():
        raise CrefError(f"pymavlink {pymavlink.__version__} has no dialects/v20/common.xml at {path}")
    return path


def run_step(cmd: list[str], what: str) -> str:
    """Run a build step; its stdout, or a CrefError with the end of its output."""
    try:
        done = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CrefError(f"{what} could not run: {exc}") from None
    if done.returncode != 0:
        detail = (done.stderr or done.stdout).strip().splitlines()[-12:]
        raise CrefError(f"{what} failed ({done.returncode}): " + " | ".join(detail))
    return done.stdout


def generate_headers(out_dir: Path) -> Path:
    """mavgen's MAVLink 2 C headers for common.xml in ``out_dir`` (reused when already there)."""
    xml = common_xml()
    stamp = out_dir / "stamp.txt"
    key = f"{pymavlink.__version__} {xml}"
    if (out_dir / "common" / "mavlink.h").is_file() and stamp.is_file() and stamp.read_text() == key:
        return out_dir
    cmd = [
        sys.executable,
        "-m",
        "pymavlink.tools.mavgen",
        "--lang=C",
        "--wire-protocol=2.0",
        "--output",
        str(out_dir),
        str(xml),
    ]
    run_step(cmd, "mavgen")
    stamp.write_text(key)
    return out_dir


def find_compiler() -> str:
    """$CC or gcc on PATH."""
    cc = os.environ.get("CC", "gcc")
    path = shutil.which(cc)
    if path is None:
        raise CrefError(
            f"C compiler {cc!r} not found on PATH (install gcc or set CC): cannot build the board reference"
        )
    return path


def build_cref(tmpdir: Path | str) -> Path:
    """Generate the headers and compile the reference into ``tmpdir``; returns the binary's path."""
    tmpdir = Path(tmpdir)
    tmpdir.mkdir(parents=True, exist_ok=True)
    cc = find_compiler()
    include = generate_headers(tmpdir / "mavlink_c")
    src_dir = tmpdir / "src"
    src_dir.mkdir(exist_ok=True)
    package_c = resources.files("firmware_bridge") / "firmware"
    for name in SOURCES + HEADERS:
        (src_dir / name).write_bytes((package_c / name).read_bytes())
    binary = tmpdir / BINARY_NAME
    cmd = [
        cc,
        *CFLAGS,
        "-isystem",
        str(include),
        f"-DBOARD_RX_COMMAND_WATCHDOG_MS={COMMAND_WATCHDOG_MS}u",
        f"-DBOARD_RX_DEFAULT_OMEGA_MAX_RAD_S={DEFAULT_OMEGA_MAX_RAD_S!r}f",
        *(str(src_dir / name) for name in SOURCES),
        "-o",
        str(binary),
    ]
    run_step(cmd, "building the board reference")
    return binary


def _parse_line(text: str) -> CrefLine:
    kind, *rest = text.split()
    try:
        if kind == "cmd":
            t_ms, time_usec, *omega = rest
            return CrefLine(
                kind,
                t_ms=int(t_ms),
                time_usec=int(time_usec),
                omega_rad_s=tuple(float.fromhex(w) for w in omega),
            )
        if kind in ("arm", "disarm", "watchdog"):
            return CrefLine(kind, t_ms=int(rest[0]))
        if kind == "reject":
            return CrefLine(kind, t_ms=int(rest[0]), reason=rest[1])
        if kind == "counters":
            return CrefLine(kind, counters={k: int(v) for k, v in (item.split("=") for item in rest)})
        if kind == "state":
            return CrefLine(kind, armed=rest[0] == "1", omega_rad_s=tuple(float.fromhex(w) for w in rest[1:]))
    except (ValueError, IndexError):
        pass
    raise CrefError(f"board reference printed an unexpected line: {text!r}")


def run_cref(
    binary: Path | str, events: Iterable[tuple[int, bytes]], omega_max_rad_s: float | None = None
) -> list[CrefLine]:
    """Feed (t_ms, bytes) pairs in order to the reference; its output, one CrefLine per line.

    A pair with no bytes only moves the clock (and so can fire the watchdog).
    """
    stdin = "".join(f"{t_ms} {data.hex()}\n" for t_ms, data in events)
    cmd = [str(binary)] + ([] if omega_max_rad_s is None else [repr(float(omega_max_rad_s))])
    try:
        done = subprocess.run(cmd, check=False, input=stdin, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CrefError(f"board reference could not run: {exc}") from None
    if done.returncode != 0:
        raise CrefError(f"board reference failed ({done.returncode}): {done.stderr.strip()}")
    return [_parse_line(line) for line in done.stdout.splitlines()]
