"""Building the board firmware, its size report, and the plant link's framing."""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys

import pytest

from firmware_bridge import plant_link as pl
from firmware_bridge.firmware_build import (
    FLASH_LIMIT_BYTES,
    RAM_LIMIT_BYTES,
    FirmwareError,
    FirmwareTargetError,
    build_firmware,
    parse_size,
)

SIZE_A = """fw.elf  :
section             size        addr
.isr_vector          192           0
.text              14904         192
.ARM.exidx             8       15096
.data                 16   536870912
.bss                5504   536870928
.stack              8192   536876432
.debug_info        41635           0
.comment              38           0
.ARM.attributes       50           0
Total             146119
"""


def test_flash_and_ram_are_read_from_the_allocated_sections():
    flash, ram, stack, sections = parse_size(SIZE_A)
    assert flash == 192 + 14904 + 8 + 16  # .data's initial values live in flash too
    assert ram == 16 + 5504 + 8192 and stack == 8192
    assert ".debug_info" not in sections and sections[".bss"] == 5504


def test_unknown_target_and_missing_toolchain_are_clear_errors(tmp_path, monkeypatch):
    with pytest.raises(FirmwareTargetError, match="unknown firmware target 'm7'"):
        build_firmware("m7", tmp_path)
    monkeypatch.setenv("PATH", str(tmp_path))  # no arm-none-eabi-gcc here
    with pytest.raises(FirmwareError, match="gcc-arm-none-eabi and libnewlib-arm-none-eabi"):
        build_firmware("m4", tmp_path / "out")


def test_the_cortex_m4_build_fits_the_papers_board_by_a_wide_margin(tmp_path):
    if shutil.which("arm-none-eabi-gcc") is None:
        if os.environ.get("CI"):
            pytest.fail("CI must build the firmware: arm-none-eabi-gcc is not installed")
        pytest.skip("arm-none-eabi-gcc not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)")
    report = build_firmware("m4", tmp_path)
    assert not report.reused
    assert 4_000 < report.flash_bytes < FLASH_LIMIT_BYTES // 20
    assert report.stack_bytes < report.ram_bytes < RAM_LIMIT_BYTES // 10
    header = subprocess.run(["arm-none-eabi-readelf", "-A", report.binary], capture_output=True, text=True).stdout
    assert "Cortex-M4" in header or "7E-M" in header
    assert "VFPv4-D16" in header and "Tag_ABI_VFP_args: VFP registers" in header  # hard float
    assert build_firmware("m4", tmp_path).reused
    done = subprocess.run([sys.executable, "-m", "fcstack", "firmware", "build", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "of 2048 KiB" in done.stdout and "of 260 KiB" in done.stdout


def test_plant_frames_survive_noise_and_a_corrupted_frame():
    nav = pl.nav_frame(7, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3), (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    motor = pl.frame(pl.MOTOR, struct.pack("<IBB4f", 7, 1, 0, 1.0, 2.0, 3.0, 4.0))
    bad = bytearray(motor)
    bad[8] ^= 0x40
    r = pl.FrameReader()
    got = r.feed(b"\x00\xa5\x11" + nav[:10]) + r.feed(nav[10:] + bytes(bad) + motor)
    assert [k for k, _ in got] == [pl.NAV, pl.MOTOR] and r.bad == 1
    m = pl.decode_motor(got[1][1])
    assert m == pl.Motor(7, True, "command", (1.0, 2.0, 3.0, 4.0))
    assert len(nav) == 6 + 56 and len(pl.nav_frame(0, (1, 0, 0, 0), (0,) * 3, (0,) * 3, (0,) * 3, (1,) * 4)) == 6 + 72
    with pytest.raises(pl.PlantLinkError):
        pl.frame(pl.NAV, bytes(256))
