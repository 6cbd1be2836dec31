"""``fcstack firmware build`` as a plain function: the build report, and bad input as InputError."""

from __future__ import annotations

import pytest

from fcstack.app.firmware import FirmwareOptions, run_firmware_build
from fcstack.core.errors import InputError


def test_the_host_build_reports_its_binary_and_is_reused(tmp_path):
    first = run_firmware_build(FirmwareOptions("host", str(tmp_path)))
    assert first["target"] == "host" and first["binary"].endswith("fw_host") and not first["reused"]
    assert first["flash_bytes"] is None  # sizes are the Cortex-M4 build's
    assert run_firmware_build(FirmwareOptions("host", str(tmp_path)))["reused"]


def test_an_unknown_target_or_a_missing_toolchain_is_bad_input(tmp_path, monkeypatch):
    with pytest.raises(InputError, match="unknown firmware target 'm7'"):
        run_firmware_build(FirmwareOptions("m7", str(tmp_path)))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(InputError, match="gcc-arm-none-eabi"):
        run_firmware_build(FirmwareOptions("m4", str(tmp_path / "out")))
