"""A writer process killed mid-flight leaves a log that reads back all but its last second."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fcstack.logs import TIME_BASE_REAL_TIME, read_log

REPO = Path(__file__).resolve().parents[2]
RATE_HZ = 250

# Writes /nav, /motor_cmd and raw tx at 250 Hz; log time = the monotonic clock (system wide on Linux),
# so the test can compare the recovered log times with the moment of the kill.
CHILD = r"""
import sys, time
from fcstack.logs import FlightLogWriter, TIME_BASE_REAL_TIME, params_metadata
from fcstack.core.types import NavSample

w = FlightLogWriter(
    sys.argv[1],
    {"vehicle": params_metadata("crash-quad", {"mass_kg": 2.605})},
    {"scenario.toml": b"duration_s = 60\n"},
    time_base=TIME_BASE_REAL_TIME,
)
w.event(time.monotonic_ns(), "arm", "armed")
period = 1.0 / int(sys.argv[3])
deadline = time.monotonic()
i = 0
while True:
    t = time.monotonic_ns()
    w.write("/nav", t, NavSample(i, (0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    w.write("/motor_cmd", t, {"time_boot_ms": i, "omega_rad_s": (600.0, 600.0, 600.0, 600.0), "saturated": False})
    w.write_raw("tx", t, i.to_bytes(4, "little") * 10)
    i += 1
    if i == 1:
        print("ready", flush=True)  # after the first sample, so the parent's clock reads later than it
    if sys.argv[2] == "exit" and i == 50:
        break  # leave without close(): atexit must finish the file
    deadline += period
    time.sleep(max(0.0, deadline - time.monotonic()))
"""


def _start(path: Path, mode: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), mode, str(RATE_HZ)],
        stdout=subprocess.PIPE,
        env=env,
        text=True,
        cwd=REPO,
    )
    assert proc.stdout.readline().strip() == "ready"
    return proc


@pytest.mark.process
def test_sigkilled_writer_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = _start(path, "run")
    start_ns = time.monotonic_ns()
    time.sleep(3.0)
    kill_ns = time.monotonic_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL

    log = read_log(path)
    assert log.complete is False and log.truncation
    assert log.metadata["vehicle"]["name"] == "crash-quad"
    assert log.attachments == {"scenario.toml": b"duration_s = 60\n"}
    assert log.time_base == TIME_BASE_REAL_TIME
    assert log.events[0].data["kind"] == "arm"

    nav = log.topic("/nav")
    assert [r.data["time_boot_ms"] for r in nav] == list(range(len(nav)))  # no gap anywhere
    assert nav[0].log_time_ns <= start_ns
    assert nav[-1].log_time_ns >= kill_ns - 1_000_000_000
    # A writer that kept up produced about 250 samples a second until the kill.
    assert len(nav) >= RATE_HZ * (nav[-1].log_time_ns - nav[0].log_time_ns) / 1e9 * 0.9
    assert len(nav) >= RATE_HZ * 1.5
    cmds = log.topic("/motor_cmd")
    assert [r.data["time_boot_ms"] for r in cmds] == list(range(len(cmds)))
    assert abs(len(cmds) - len(nav)) <= 1
    frames = log.raw["tx"]
    assert [f.data for f in frames] == [i.to_bytes(4, "little") * 10 for i in range(len(frames))]


@pytest.mark.process
def test_writer_left_open_is_finished_at_exit(tmp_path):
    path = tmp_path / "exited.mcap"
    proc = _start(path, "exit")
    assert proc.wait(timeout=10) == 0
    log = read_log(path)
    assert log.complete is True and log.truncation == ""
    assert len(log.topic("/nav")) == 50 and len(log.raw["tx"]) == 50
