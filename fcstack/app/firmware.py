"""``fcstack firmware build``: the board firmware in C, cross-compiled for the Cortex-M4 (or the host)."""

from __future__ import annotations

from dataclasses import dataclass

from fcstack.core.errors import InputError
from firmware_bridge.firmware_build import FirmwareError, FirmwareTargetError, build_firmware


@dataclass(frozen=True, slots=True)
class FirmwareOptions:
    target: str = "m4"  # "m4": Cortex-M4F for the MPS2 AN386; "host": the test build
    out: str = "build/firmware"


def run_firmware_build(opts: FirmwareOptions) -> dict:
    """Build (or reuse) the firmware; the build report, with flash and RAM use for the Cortex-M4."""
    try:
        return build_firmware(opts.target, opts.out).as_dict()
    except (FirmwareError, FirmwareTargetError) as e:
        raise InputError(str(e)) from None
