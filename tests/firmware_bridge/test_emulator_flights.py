"""`fcstack fly` against `fcstack board` over a pseudo-terminal, as real processes: flights, pacing, faults, unplugging."""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink
from rt_procs import REALTIME_ARGS

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.link.codec import MavlinkCodec
from fcstack.logs import read_log
from fcstack.runtime.companion import Companion
from fcstack.runtime.loop import run
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from firmware_bridge.cref import build_cref, run_cref
from firmware_bridge.pty_link import PtyLink

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)}
BAUD = 921600
BAD_VALUES = ("non_finite", "negative", "above_max")

pytestmark = pytest.mark.process


def fcstack(*args: str) -> list[str]:
    return [sys.executable, "-m", "fcstack", *args]


@dataclass
class Board:
    proc: subprocess.Popen
    device: str

    def result(self, timeout_s: float = 30.0) -> dict:
        out, err = self.proc.communicate(timeout=timeout_s)
        assert out.strip(), f"the board printed no summary: {err}"
        assert "Traceback" not in err, err
        return json.loads(out)


@contextlib.contextmanager
def board(tmp_path: Path, *args: str):
    ready = tmp_path / f"board-{time.monotonic_ns()}.ready"
    log = [] if "--log" in args else ["--no-log"]
    proc = subprocess.Popen(fcstack("board", "--pty", "--json", "--ready-file", str(ready), *REALTIME_ARGS, *log, *args), cwd=REPO,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 30.0
        while not (ready.exists() and ready.read_text().strip()):
            if proc.poll() is not None or time.monotonic() > end:
                pytest.fail(f"the board did not start: {proc.communicate(timeout=5)[1] if proc.poll() is not None else ''}")
            time.sleep(0.02)
        yield Board(proc, ready.read_text().strip())
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@dataclass
class Flight:
    rc: int
    summary: dict | None
    stderr: str
    wall_s: float


def fly(device: str, *args: str, timeout_s: float = 120.0, baud: int = BAUD) -> Flight:
    log = [] if "--log" in args else ["--no-log"]
    t0 = time.monotonic()
    done = subprocess.run(fcstack("fly", "--connect", f"{device},{baud}", "--json", "--wait", "20", *REALTIME_ARGS, *log, *args),
                          cwd=REPO, env=ENV, capture_output=True, text=True, timeout=timeout_s)
    wall = time.monotonic() - t0
    assert "Traceback" not in done.stderr, done.stderr
    return Flight(done.returncode, json.loads(done.stdout) if done.stdout.strip() else None, done.stderr, wall)


def start_fly(device: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(fcstack("fly", "--connect", f"{device},{BAUD}", "--json", "--no-log", "--wait", "20", *REALTIME_ARGS,
                                    *args),
                            cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_for_stderr(proc: subprocess.Popen, text: bytes, timeout_s: float = 30.0) -> bytes:
    """Read the process's stderr until ``text`` shows up; what was read."""
    seen = b""
    fd = proc.stderr.fileno()
    end = time.monotonic() + timeout_s
    while text not in seen:
        left = end - time.monotonic()
        assert left > 0 and proc.poll() is None, f"never saw {text!r}: {seen!r}"
        if select.select([fd], [], [], left)[0]:
            seen += os.read(fd, 4096)
    return seen


def assert_tracks(truth: dict, rms_m: float = 1.5, max_m: float = 3.0) -> None:
    assert truth["pos_err_rms_m"] < rms_m, truth
    assert truth["pos_err_max_m"] < max_m, truth


def scenario_file(tmp_path: Path, control_hz: int, duration_s: float) -> Path:
    path = tmp_path / f"hover-{control_hz}.toml"
    path.write_text(f'name = "hover-{control_hz}"\ndescription = "Hover at the origin at {control_hz} Hz."\n'
                    f'duration_s = {duration_s}\nmode = "position"\n\n[rates]\ncontrol_hz = {control_hz}\n\n'
                    '[trajectory]\nkind = "hover"\n')
    return path


# --- flights ---------------------------------------------------------------------------------------


@pytest.mark.long
def test_case_b_lockstep_through_the_pty(tmp_path):
    with board(tmp_path, "--lockstep", "--scenario", "case-b") as b:
        f = fly(b.device, "--trajectory", "spiral", timeout_s=600)
        s = b.result()
    assert f.rc == 0 and f.summary["ok"], f.stderr
    assert f.summary["mode"] == "lockstep" and f.summary["samples"] >= 25000
    assert s["ok"], s["reason"]
    assert s["sim_time_s"] >= 100.0
    assert_tracks(s["truth"])
    # A clean line, but not a reader that never stalls: on a busy machine the companion may stop reading
    # long enough for the board's re-sent samples to fill the pty, and a write that is cut loses a
    # frame's tail, as a UART overrun does (counted in line.writes_cut). Each cut may cost the companion
    # a CRC error and a resynchronization; nothing else may.
    cuts = s["line"]["writes_cut"]
    for side, counters, allowed in (("board", s["link"], 0), ("fly", f.summary["link"], 2 * cuts)):
        assert counters["crc_errors"] + counters["parse_errors"] <= allowed, (
            f"{side} counted errors on a clean line: board link {s['link']}, fly link {f.summary['link']}, "
            f"down {s['line_down']}, up {s['line_up']}, line {s['line']}")
    assert s["line_down"]["bits_flipped"] == 0 and s["line_up"]["bytes_dropped"] == 0
    print(f"\nlockstep Case B over the pty: {f.wall_s:.1f} s wall for 100 s simulated; "
          f"fly latency p50 {f.summary['latency_us']['p50']:.0f} us p99 {f.summary['latency_us']['p99']:.0f} us; "
          f"max queueing {s['line_down']['max_queue_delay_ms']:.2f} ms down")


@pytest.mark.long
def test_case_b_real_time_through_the_pty(tmp_path):
    with board(tmp_path, "--scenario", "case-b", "--duration", "10") as b:
        f = fly(b.device, "--trajectory", "spiral", "--duration", "10")
        s = b.result()
    assert f.rc == 0 and f.summary["ok"], f.stderr
    assert f.summary["mode"] == "real time"
    assert s["ok"], s["reason"]
    assert s["sim_time_s"] >= 9.9
    assert_tracks(s["truth"])
    assert s["late_periods"] < 0.1 * s["samples_sent"]
    assert f.summary["samples"] >= 0.95 * 2500


# --- pacing and the budget -------------------------------------------------------------------------


def test_rate_over_budget_is_refused_at_start():
    port = PtyLink()
    try:
        f = fly(port.device, "--rate", "1000", timeout_s=30)
        assert port.recv(0.2) == b""  # refused before the port was even opened
    finally:
        port.close()
    assert f.rc == 2 and f.summary is None
    lines = f.stderr.strip().splitlines()
    assert len(lines) == 1, f.stderr
    assert "--rate 1000" in lines[0] and "board->companion" in lines[0] and "limit 80 %" in lines[0]


@pytest.mark.long
def test_500_hz_near_budget_flies_with_the_line_latency(tmp_path):
    runs = {}
    for hz in (250, 500):
        with board(tmp_path, "--scenario", str(scenario_file(tmp_path, hz, 5.0))) as b:
            f = fly(b.device, "--rate", str(hz), "--duration", "5")
            s = b.result()
        assert f.rc == 0 and f.summary["ok"], f.stderr
        assert s["ok"], s["reason"]
        assert "serial link budget" in f.stderr and f"{hz} Hz control" in f.stderr
        runs[hz] = (f, s)
    s250, s500 = runs[250][1], runs[500][1]
    for f, s in runs.values():
        down, up = s["line_down"], s["line_up"]
        # A sample takes its bytes' time on the wire, and the rpm burst waits behind it.
        assert down["latency_p50_ms"] >= 0.5 and up["latency_p50_ms"] >= 0.4
        assert down["max_queue_delay_ms"] >= 0.5
        assert f.summary["latency_us"]["n"] >= 0.95 * f.summary["samples"]
    assert 1.6 < s500["line_down"]["load"] / s250["line_down"]["load"] < 2.2
    # Upward the line carries the answers, which come only in flight: bytes, not the load over the whole run,
    # whose length includes however long the companion took to start.
    assert 1.6 < s500["line_up"]["bytes"] / s250["line_up"]["bytes"] < 2.2

    # The line's round trip against the control period: about a quarter of it at 250 Hz, half at 500 Hz.
    def share(hz):
        s = runs[hz][1]
        return (s["line_down"]["latency_p50_ms"] + s["line_up"]["latency_p50_ms"]) * hz / 1000.0

    assert share(500) > 1.8 * share(250) and share(500) > 0.45
    print()
    for hz, (f, s) in runs.items():
        print(f"{hz} Hz: fly latency p50 {f.summary['latency_us']['p50']:.0f} us p99 "
              f"{f.summary['latency_us']['p99']:.0f} us; down load {s['line_down']['load']:.2f}, line latency p50 "
              f"{s['line_down']['latency_p50_ms']:.2f} ms, max queueing {s['line_down']['max_queue_delay_ms']:.2f} ms "
              f"down / {s['line_up']['max_queue_delay_ms']:.2f} ms up; round trip {100 * share(hz):.0f} % of the period")


# --- faults on the line ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cref(tmp_path_factory):
    return build_cref(tmp_path_factory.mktemp("emulator_cref"))


def _read_capture(path: Path) -> list[tuple[int, bytes]]:
    events = []
    for line in path.read_text().splitlines():
        t_ms, hex_bytes = line.split()
        events.append((int(t_ms), bytes.fromhex(hex_bytes)))
    return events


def _sent_commands(frames: list[bytes]) -> dict[int, tuple]:
    """time_usec -> the four float32 speeds, from the stack's own record of what it sent."""
    mav = mavlink.MAVLink(None)
    sent: dict[int, tuple] = {}
    for frame in frames:
        for msg in mav.parse_buffer(frame) or ():
            if msg.get_type() == "ACTUATOR_OUTPUT_STATUS":
                omega = tuple(msg.actuator[:4])
                assert sent.setdefault(msg.time_usec, omega) == omega  # a repeat is the same answer
    return sent


def _fly_through_faults(tmp_path: Path, seed: int) -> tuple[Flight, dict, Path, Path]:
    capture, fly_log = tmp_path / f"rx-{seed}.txt", tmp_path / f"fly-{seed}.mcap"
    with board(tmp_path, "--scenario", "case-b", "--duration", "10", "--bit-error-rate", "1e-4",
               "--drop-rate", "0.001", "--seed", str(seed), "--capture-rx", str(capture)) as b:
        f = fly(b.device, "--trajectory", "spiral", "--duration", "10", "--log", str(fly_log), "--log-raw")
        s = b.result()
    return f, s, capture, fly_log


@pytest.mark.long
@pytest.mark.parametrize("seed", [3, 4])
def test_bit_errors_and_drops(tmp_path, cref, seed):
    f, s, capture, fly_log = _fly_through_faults(tmp_path, seed)
    assert f.summary is not None and f.rc in (0, 1), f.stderr
    assert f.summary["sim_time_s"] >= 9.9, f.summary["reason"]
    # About 14 % of the navigation samples are lost on this line; the controller steps by the time
    # between the samples it gets, so Case B's in-process bounds still hold.
    assert_tracks(s["truth"], rms_m=1.5, max_m=3.0)
    link = f.summary["link"]
    assert link["crc_errors"] + link["parse_errors"] > 0
    assert s["link"]["crc_errors"] + s["link"]["parse_errors"] > 0
    assert s["line_down"]["bits_flipped"] > 0 and s["line_up"]["bytes_dropped"] > 0
    assert f.summary["commands_suppressed"] == 0
    assert not any(s["commands_rejected"].get(k) for k in BAD_VALUES), s["commands_rejected"]

    # The C reference, fed exactly what reached the board, decodes the stack's commands to the bit.
    frames = [r.data for r in read_log(fly_log).raw["tx"]]
    sent = _sent_commands(frames)
    events = _read_capture(capture)
    out = run_cref(cref, events)
    decoded = [line for line in out if line.kind == "cmd"]
    assert not [line for line in out if line.kind in ("watchdog", "reject")]
    for line in decoded:
        assert line.time_usec in sent, line
        assert line.omega_rad_s == sent[line.time_usec], line
    counters = next(line.counters for line in out if line.kind == "counters")
    assert counters["parse_errors"] > 0

    # Every command the stack's own stream parser (fcstack.link.codec, written apart from the C) finds in
    # the bytes that reached the board is among the decoded ones: after a frame fails its CRC both parse
    # again from the byte after that frame's start, so neither a corrupted length nor a chain of false
    # start bytes can swallow an intact frame. Not "every frame that arrived unaltered": a byte dropped
    # from a frame's CRC can leave it complete with the next frame's start byte (a frame ending in fd fd
    # lost one fd), and then no parser sees that next frame. (The capture's last frame's worth of bytes
    # is left out: a bad frame begun there had no bytes left to fail on before the run ended.)
    rx = b"".join(data for _, data in events)
    got = {line.time_usec for line in decoded}
    parser = MavlinkCodec(0, 0, monitor=True)
    must = {m.time_usec for m in parser.feed(rx[:-280])
            if type(m).id == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS}
    assert parser.counters.crc_errors > 0
    assert len(must) > 0.5 * len(sent)
    assert must <= got, sorted(must - got)[:5]
    assert len(got) > 0.8 * len(sent)
    print(f"\nC reference: {len(got)} commands decoded of {len(sent)} sent, {len(must)} of them had to be; "
          f"its parse errors {counters['parse_errors']}; fly crc/parse errors {link['crc_errors']}/{link['parse_errors']}")


# --- unplugging and bad devices --------------------------------------------------------------------


def test_killing_the_board_mid_flight_is_a_navigation_loss(tmp_path):
    with board(tmp_path, "--scenario", "hover", "--duration", "60") as b:
        proc = start_fly(b.device, "--duration", "30")
        try:
            wait_for_stderr(proc, b"arming")
            time.sleep(1.0)
            assert proc.poll() is None
            b.proc.send_signal(signal.SIGKILL)
            t_kill = time.monotonic()
            out, err = proc.communicate(timeout=10)
            t_exit = time.monotonic()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    err = err.decode()
    assert proc.returncode == 1
    assert t_exit - t_kill < 1.5
    summary = json.loads(out)
    assert not summary["ok"] and summary["samples"] > 100
    assert "link lost" in summary["reason"] and "navigation loss" in summary["reason"]
    assert b.device in summary["reason"]
    assert f"fcstack fly: link lost: {b.device}" in err
    assert "Traceback" not in err
    print(f"\nfly exited {t_exit - t_kill:.3f} s after the board was killed")


def test_the_companion_going_away_ends_the_board_run(tmp_path):
    with board(tmp_path, "--scenario", "hover", "--duration", "60") as b:
        proc = start_fly(b.device, "--duration", "30")
        try:
            wait_for_stderr(proc, b"arming")
            time.sleep(0.5)
            proc.send_signal(signal.SIGKILL)
            proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        s = b.result(10)
    assert b.proc.returncode == 1
    assert not s["ok"] and "command watchdog" in s["reason"]


def test_missing_device_is_a_one_line_error():
    f = fly("/dev/does-not-exist", timeout_s=30)
    assert f.rc == 2 and f.summary is None
    assert f.stderr.strip() == "fcstack: error: /dev/does-not-exist,921600: no such device"


def test_port_in_use_is_a_one_line_error():
    port = PtyLink()
    holder = open_link(f"{port.device},{BAUD}")
    try:
        f = fly(port.device, timeout_s=30)
    finally:
        holder.close()
        port.close()
    assert f.rc == 2 and f.summary is None
    assert f.stderr.strip() == f"fcstack: error: {port.device},{BAUD}: port in use by another process"


def test_board_on_a_missing_port_is_a_one_line_error():
    done = subprocess.run(fcstack("board", "--port", "/dev/does-not-exist", "--no-log"), cwd=REPO, env=ENV,
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    assert done.stderr.strip() == "fcstack: error: /dev/does-not-exist,921600: no such device"


def test_board_on_a_real_port(tmp_path):
    """--port: the board opens an existing serial device; here a pty whose other end this test flies."""
    wire = PtyLink()
    ready = tmp_path / "ready"
    proc = subprocess.Popen(fcstack("board", "--port", wire.device, "--lockstep", "--scenario", "hover", "--duration",
                                    "2", "--json", "--no-log", "--ready-file", str(ready)),
                            cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 30
        while not ready.exists() and proc.poll() is None and time.monotonic() < end:
            time.sleep(0.02)
        vehicle, scenario = load_vehicle(), load_scenario("hover")
        comp = Companion(TlcController(vehicle, load_gains(), 250, "position"), make_reference(scenario.trajectory),
                         2.0, time.monotonic(), vehicle.omega_max_rad_s)
        run(wire, comp)
        out, err = proc.communicate(timeout=30)
    finally:
        wire.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert comp.exit_code == 0, comp.reason
    assert comp.lockstep and comp.stats.samples == 501
    s = json.loads(out)
    assert proc.returncode == 0 and s["ok"], err
    assert s["device"] == wire.device and s["commands_applied"] == 501
    assert s["line_down"]["latency_max_ms"] < 1e-3  # the hardware paces: the lines add nothing
