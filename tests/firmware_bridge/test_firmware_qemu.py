"""The board firmware on QEMU's emulated Cortex-M4 (``fcstack board --qemu``), flown by ``fcstack fly``.

Real processes over a pty, as in test_emulator_flights.py (whose helpers these reuse). Without the Arm
toolchain and QEMU these tests are skipped, except under CI (``CI`` set), where they must run.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from fw_sim import PyBoard, fly_in_process
from pymavlink.dialects.v20 import common as mavlink
from rt_procs import REALTIME_ARGS
from test_emulator_flights import (
    ENV,
    REPO,
    Board,
    assert_tracks,
    fcstack,
    fly,
    scenario_file,
    start_fly,
    wait_for_stderr,
)

from fcstack.config import load_scenario, load_vehicle
from fcstack.core import wire as c
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.sim.metrics import TruthGrader
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from firmware_bridge.firmware_build import APT_PACKAGES, build_firmware
from sitl.board import BoardCore

pytestmark = pytest.mark.process


@pytest.fixture(scope="module")
def elf(tmp_path_factory):
    missing = [tool for tool in ("arm-none-eabi-gcc", "qemu-system-arm") if shutil.which(tool) is None]
    if missing:
        why = f"{', '.join(missing)} not installed (Debian: {' '.join(APT_PACKAGES)})"
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the firmware tests: {why}")
        pytest.skip(why)
    return build_firmware("m4", tmp_path_factory.mktemp("fw_m4")).binary


@contextlib.contextmanager
def qemu_board(tmp_path: Path, elf: str, *args: str):
    ready = tmp_path / f"qemu-{time.monotonic_ns()}.ready"
    proc = subprocess.Popen(fcstack("board", "--qemu", "--firmware", elf, "--json", "--no-log", "--ready-file",
                                    str(ready), *REALTIME_ARGS, *args),
                            cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60.0
        while not (ready.exists() and ready.read_text().strip()):
            if proc.poll() is not None or time.monotonic() > end:
                err = proc.communicate(timeout=5)[1] if proc.poll() is not None else ""
                pytest.fail(f"the emulated board did not start: {err}")
            time.sleep(0.05)
        yield Board(proc, ready.read_text().strip())
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


def expected_lockstep_truth(duration_s: float) -> dict:
    """Case B in lockstep against the Python board, in process: lockstep runs are exactly repeatable."""
    vehicle, scenario = load_vehicle(), load_scenario("case-b")
    grader = TruthGrader(make_reference(scenario.trajectory))
    board = PyBoard(BoardCore(vehicle, scenario, True, 0.0, duration_s, tap=grader))
    _, comp = fly_in_process(board, True, duration_s, scenario, vehicle, max_ms=10**7)
    assert comp.exit_code == 0, comp.reason
    return grader.summary()


@pytest.mark.long
def test_lockstep_case_b_through_the_emulated_cortex_m4(tmp_path, elf):
    duration = "20"
    with qemu_board(tmp_path, elf, "--lockstep", "--scenario", "case-b", "--duration", duration) as b:
        f = fly(b.device, "--trajectory", "spiral", "--duration", duration, timeout_s=900)
        s = b.result(60)
    assert f.rc == 0 and f.summary["ok"], f.stderr
    assert f.summary["mode"] == "lockstep" and f.summary["samples"] == 5001
    assert s["ok"], s["reason"]
    assert s["sim_time_s"] >= 20.0
    # The bounds of the `board --pty` flight, and more: in lockstep the firmware flies the same path,
    # to the last bit, as the Python board does.
    assert_tracks(s["truth"])
    want = expected_lockstep_truth(20.0)
    for key, value in want.items():
        assert s["truth"][key] == pytest.approx(value, rel=1e-9), key
    st = s["firmware_status"]
    assert st["commands_applied"] == 5001 and st["parse_errors"] == 0 and st["plant_bad_frames"] == 0
    # The firmware streams before the companion opens the port, byte by byte as a UART does: opening it
    # (pyserial flushes the input) may cut one frame, whose tail is the one parse error allowed.
    assert f.summary["link"]["crc_errors"] == 0 and f.summary["link"]["parse_errors"] <= 1
    # The firmware's own timing, as it reports it (DEBUG_VECT) and counts it (a timer at the CPU clock,
    # instructions under -icount): receiving a 40-byte frame costs thousands of instructions, not millions.
    cyc = s["cycles"]
    assert cyc["counter"].startswith("cmsdk timer0") and cyc["emulated_time"].startswith("instructions")
    assert set(s["debug_vect"]) == {"rx_cyc", "cmd_cyc"}
    frame, cmd = cyc["per_frame"], cyc["per_command"]
    assert frame["n"] >= 5001 and cmd["n"] == 5001
    assert 500 < frame["mean_instructions"] < 50_000 and frame["max_instructions"] < 500_000
    assert 100 < cmd["mean_instructions"] < frame["mean_instructions"]
    print(f"\nqemu lockstep Case B 20 s: {f.wall_s:.1f} s wall; truth {s['truth']}; per frame "
          f"{frame['mean_instructions']:.0f} instructions (max {frame['max_instructions']:.0f}), per command "
          f"{cmd['mean_instructions']:.0f} (max {cmd['max_instructions']:.0f})")


def test_a_killed_companion_stops_the_motors_within_200_ms_and_a_period(tmp_path, elf):
    # 100 Hz: the emulated UARTs (one byte per QEMU main-loop turn) then keep up even on a busy machine.
    # The companion keeps the 2 s navigation rule (--lockstep) so that a late sample cannot end the flight
    # before the kill; the board runs in real time.
    rate = 100
    period_ms = 1000 // rate
    scenario = scenario_file(tmp_path, rate, 60.0)
    with qemu_board(tmp_path, elf, "--scenario", str(scenario)) as b:
        proc = start_fly(b.device, "--duration", "30", "--lockstep", "--rate", str(rate))
        try:
            wait_for_stderr(proc, b"arming")
            time.sleep(2.5)
            assert proc.poll() is None, proc.communicate(timeout=10)[1].decode(errors="replace")[-2000:]
            proc.send_signal(signal.SIGKILL)
            proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        s = b.result(30)
    assert b.proc.returncode == 1 and not s["ok"]
    assert "watchdog" in s["reason"], s["reason"]
    st = s["firmware_status"]
    assert st["watchdogs"] == 1 and st["armed"] == 0 and st["last_why"] == 3
    assert st["commands_applied"] > 100
    # On the firmware's clock: at 200 ms, never before, at the first poll after it (polls come every
    # millisecond, unless the host stalled the emulated CPU: the firmware reports the gap).
    after, gap = st["watchdog_after_ms"], st["watchdog_poll_gap_ms"]
    assert c.COMMAND_WATCHDOG_MS <= after < c.COMMAND_WATCHDOG_MS + max(gap, 1)
    if gap <= 1:
        assert after <= c.COMMAND_WATCHDOG_MS + period_ms
    # On the host's clock, from the moment QEMU's UART took the companion's last byte to the motors' stop
    # frame (the last byte may belong to a heartbeat or a cut frame, up to a period after the last
    # command). Never early; late only by the emulator: its clock falls behind the wall when the host
    # starves it (measured over the run), plus a margin for its own delays.
    rate_fw = min(1.0, s["firmware_clock_rate"])
    host_ms = s["stop_after_last_input_ms"]
    assert c.COMMAND_WATCHDOG_MS - period_ms - 1 <= host_ms <= (c.COMMAND_WATCHDOG_MS + period_ms) / rate_fw + 60
    assert any(t.startswith("command watchdog") for t in s["statustext"])
    print(f"\nwatchdog: {after} ms on the firmware's clock (poll gap {gap} ms), {host_ms:.1f} ms on the host's; "
          f"the firmware's clock ran at {s['firmware_clock_rate']:.3f} s per host second")


def _wait_for(link, codec: MavlinkCodec, want, timeout_s: float = 20.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        for msg in codec.feed(link.recv(0.05)):
            if want(msg):
                return msg
    pytest.fail("the emulated board never sent what was expected")


def test_bad_commands_are_rejected_and_counted_by_the_firmware(tmp_path, elf):
    with qemu_board(tmp_path, elf, "--lockstep", "--scenario", "hover", "--duration", "10") as b:
        link = open_link(f"{b.device},{c.SERIAL_BAUD}")
        mav = MavlinkCodec(*COMPANION, peer=BOARD)
        try:
            link.send(mav.heartbeat(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID))
            _wait_for(link, mav, lambda m: m.get_type() == "HEARTBEAT")
            link.send(mav.command_long_arm(True, *BOARD))
            _wait_for(link, mav, lambda m: m.get_type() == "COMMAND_ACK")
            first = _wait_for(link, mav, lambda m: m.get_type() == "LOCAL_POSITION_NED").time_boot_ms
            ok = (400.0, 400.0, 400.0, 400.0)
            for omega, active, usec in (((400.0, math.nan, 400.0, 400.0), 0b1111, 0),
                                        ((400.0, 400.0, -1.0, 400.0), 0b1111, 0),
                                        ((400.0, 400.0, 400.0, 1000.5), 0b1111, 0),
                                        (ok, 0b0111, 0), (ok, 0b1111, 500)):
                msg = mavlink.MAVLink_actuator_output_status_message(first * 1000 + usec, active,
                                                                    list(omega) + [0.0] * 28)
                link.send(mav.encode(msg))
            link.send(mav.actuator_output_status(first, ok))  # the one valid answer: lockstep steps
            nxt = _wait_for(link, mav, lambda m: m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms > first)
            assert nxt.time_boot_ms == first + 4
            link.send(mav.command_long_arm(False, *BOARD))
            _wait_for(link, mav, lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128)
        finally:
            link.close()
        s = b.result(30)
    assert s["ok"], s["reason"]
    assert s["commands_rejected"] == {"mask": 1, "time": 1, "nonfinite": 1, "negative": 1, "above_max": 1}
    assert s["commands_applied"] == 1 and s["firmware_status"]["last_why"] == 2


def test_a_noisy_line_is_survived(tmp_path, elf):
    with qemu_board(tmp_path, elf, "--lockstep", "--scenario", "case-b", "--duration", "3",
                    "--bit-error-rate", "1e-4", "--seed", "5") as b:
        f = fly(b.device, "--trajectory", "spiral", "--duration", "3", timeout_s=600)
        s = b.result(60)
    assert f.rc == 0 and f.summary["ok"], f.stderr
    assert s["ok"], s["reason"]
    assert s["sim_time_s"] >= 3.0 and s["commands_applied"] == 751
    assert s["line_down"]["bits_flipped"] > 0 and s["line_up"]["bits_flipped"] > 0
    assert s["firmware_status"]["parse_errors"] > 0  # the firmware saw corrupted frames and resynchronised
    assert s["resends"] > 0  # and lockstep recovered the samples the companion lost
    assert not any(s["commands_rejected"].values()), s["commands_rejected"]
    assert_tracks(s["truth"])


def test_a_signed_flight_through_the_emulated_board(tmp_path, elf):
    key = tmp_path / "key"
    key.write_bytes(bytes(range(100, 132)))
    with qemu_board(tmp_path, elf, "--lockstep", "--scenario", "hover", "--duration", "1",
                    "--signing-key", str(key)) as b:
        f = fly(b.device, "--duration", "1", "--signing-key", str(key), timeout_s=300)
        s = b.result(60)
    assert f.rc == 0 and f.summary["ok"], f.stderr
    link = f.summary["link"]
    assert link["signature_failures"] == 0 and link["unsigned_rejected"] == 0 and link["frames_received"] > 500
    assert s["ok"] and s["commands_applied"] == 251, s["reason"]
    assert set(s["debug_vect"]) == {"rx_cyc", "cmd_cyc"}  # read with the key, on their way to the companion
