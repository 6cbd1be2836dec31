"""``fcstack demo``: a SITL child process in lockstep and ``fly`` against it over UDP, logs and plots."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from fcstack.app.common import Progress, check_foxglove, no_progress
from fcstack.app.fly import FlyOptions, run_fly
from fcstack.app.logs import plot_log
from fcstack.config import load_scenario
from fcstack.core.errors import InputError
from fcstack.logtrace import true_attitude_error_max

SITL_START_TIMEOUT_S = 20.0


@dataclass(frozen=True, slots=True)
class DemoOptions:
    out: str | None = None  # None: ./flights/demo-<time>
    scenario: str = "case-b"
    duration_s: float | None = None  # None: the scenario's
    real_time: bool = False
    plots: bool = True
    foxglove: str | None = None  # HOST:PORT: stream the companion's flight live to Foxglove
    quiet: bool = False  # no status line
    log_raw: bool = False  # both logs keep the 250 Hz stream's raw MAVLink frames too


def run_demo(opts: DemoOptions, progress: Progress = no_progress, status: Progress = no_progress) -> dict:
    """The result: the output folder, the companion's and the SITL's summaries, the true tracking, plots.
    ``status``: where the flight's status line goes (unless ``opts.quiet``)."""
    check_foxglove(opts.foxglove)
    scenario = load_scenario(opts.scenario)  # fail early on a bad name
    out = Path(opts.out or Path("flights") / time.strftime("demo-%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    ready = Path(tempfile.mkdtemp()) / "ready"
    sitl_cmd = [sys.executable, "-m", "fcstack", "sitl", "--listen", "udpin:127.0.0.1:0", "--scenario", opts.scenario,
                "--json", "--ready-file", str(ready), "--log", str(out / "sitl.mcap"), "--quiet"]
    if not opts.real_time:
        sitl_cmd.append("--lockstep")
    if opts.duration_s:
        sitl_cmd += ["--duration", str(opts.duration_s)]
    if opts.log_raw:
        sitl_cmd.append("--log-raw")
    progress(f"starting the SITL ({opts.scenario}, {'real time' if opts.real_time else 'lockstep'})")
    proc = subprocess.Popen(sitl_cmd, stdout=subprocess.PIPE, text=True, env={**os.environ})
    try:
        t0 = time.monotonic()
        while not ready.exists() or not ready.read_text().strip():
            if proc.poll() is not None or time.monotonic() - t0 > SITL_START_TIMEOUT_S:
                raise InputError("the SITL did not start")
            time.sleep(0.02)
        addr = ready.read_text().strip()
        fly_summary = run_fly(FlyOptions(
            connect=f"udpout:{addr}", trajectory="spiral" if scenario.trajectory.kind == "spiral" else "hover",
            log=str(out / "flight.mcap"), duration_s=opts.duration_s or scenario.duration_s,
            rate_hz=scenario.control_hz, foxglove=opts.foxglove, quiet=opts.quiet, log_raw=opts.log_raw),
            progress, status)
        sitl_out, _ = proc.communicate(timeout=30)
        sitl_summary = json.loads(sitl_out) if sitl_out.strip() else {}
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)
    result = {"out": str(out), "scenario": scenario.name, "trajectory": scenario.trajectory.kind,
              "fly": fly_summary, "sitl": sitl_summary, "tracking": dict(sitl_summary.get("truth", {}))}
    if (out / "sitl.mcap").exists() and (out / "flight.mcap").exists():
        result["tracking"]["xi_max"] = true_attitude_error_max(out / "sitl.mcap", out / "flight.mcap")
    if opts.plots:
        try:
            result["plots"] = [str(p) for p in plot_log(out / "flight.mcap", out / "plots")]
        except InputError as e:  # e.g. matplotlib missing: the flight itself still counts
            progress(f"no plots: {e}")
            result["plots"] = []
    result["ok"] = bool(fly_summary["ok"] and sitl_summary.get("ok"))
    return result
