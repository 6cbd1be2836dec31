"""A real `fcstack fly` killed mid-flight leaves a log that `log info` and `replay` recover; SIGTERM closes it."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fcstack.logs import log_info, read_log
from fcstack.replay import replay

pytestmark = pytest.mark.process


def _start_sitl(tmp: Path, lockstep: bool, duration: float):
    ready = tmp / "ready"
    cmd = [sys.executable, "-m", "fcstack", "sitl", "--listen", "udpin:127.0.0.1:0", "--scenario", "case-b",
           "--duration", str(duration), "--no-log", "--json", "--ready-file", str(ready)]
    if lockstep:
        cmd.append("--lockstep")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while not (ready.exists() and ready.read_text().strip()):
        assert proc.poll() is None and time.monotonic() - t0 < 20, "the SITL did not start"
        time.sleep(0.02)
    return proc, ready.read_text().strip()


def _start_fly(addr: str, log: Path, duration: float):
    return subprocess.Popen([sys.executable, "-m", "fcstack", "fly", "--connect", f"udpout:{addr}",
                             "--trajectory", "spiral", "--duration", str(duration), "--json", "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_armed(log: Path, fly, timeout=20.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert fly.poll() is None, fly.stderr.read()
        if log.exists() and log.stat().st_size > 20_000:
            return
        time.sleep(0.05)
    raise AssertionError("the flight did not start logging")


def test_sigkill_mid_flight_recovers_all_but_the_last_second(tmp_path):
    sitl, addr = _start_sitl(tmp_path, lockstep=False, duration=30.0)
    log = tmp_path / "flight.mcap"
    fly = _start_fly(addr, log, 30.0)
    try:
        _wait_armed(log, fly)
        time.sleep(3.0)
        fly.send_signal(signal.SIGKILL)
        fly.wait(10)
        sitl_out, _ = sitl.communicate(timeout=20)
    finally:
        for p in (fly, sitl):
            if p.poll() is None:
                p.kill()
    board = json.loads(sitl_out)
    assert not board["ok"] and "watchdog" in board["reason"]
    flown_s = board["sim_time_s"]  # what the board simulated before its watchdog stopped it
    info = log_info(log)
    assert info["complete"] is False
    flight = read_log(log)
    navs = flight.topic("/nav")
    t_ref = [r.data["t_s"] for r in flight.topic("/reference")]
    assert navs and t_ref
    # Everything but at most the last second is there (the watchdog adds 0.2 s after the kill).
    assert t_ref[-1] >= flown_s - 0.2 - 1.0
    assert flight.metadata["fcstack"]["time_base"].startswith("real time")
    r = replay(log)
    assert r["complete"] is False
    assert r["samples"] == len(navs) and r["max_abs_diff_rad_s"] == 0.0


def test_sigterm_closes_the_log_properly(tmp_path):
    sitl, addr = _start_sitl(tmp_path, lockstep=True, duration=100.0)
    log = tmp_path / "flight.mcap"
    fly = _start_fly(addr, log, 100.0)
    try:
        _wait_armed(log, fly)
        time.sleep(0.5)
        fly.send_signal(signal.SIGTERM)
        out, err = fly.communicate(timeout=20)
        sitl.communicate(timeout=20)
    finally:
        for p in (fly, sitl):
            if p.poll() is None:
                p.kill()
    assert fly.returncode == 130  # interrupted, as the README promises
    summary = json.loads(out)
    assert summary["reason"] == "interrupted"
    info = log_info(log)
    assert info["complete"] is True
    kinds = [e["kind"] for e in info["events"]]
    assert "arm" in kinds and "error" in kinds
    assert replay(log)["max_abs_diff_rad_s"] == 0.0
    assert os.path.getsize(log) > 0
