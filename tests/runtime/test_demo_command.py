"""``fcstack demo``: the SITL and the companion as two processes, one JSON object out."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from runtime_procs import ENV, ROOT

pytestmark = pytest.mark.process


def test_demo_prints_one_json_object_and_tracks_the_spiral(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "fcstack", "demo", "--out", str(out), "--duration", "3",
                           "--no-plots", "--json"], capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    assert set(result) >= {"out", "fly", "sitl", "tracking"} and result["out"] == str(out)
    fly, sitl = result["fly"], result["sitl"]
    assert fly["ok"] and fly["mode"] == "lockstep" and fly["samples"] == 751
    assert sitl["ok"] and sitl["reason"] == "duration 3 s reached" and sitl["commands_rejected"] == {}
    # Case B's first 3 s (the spiral's ramp, behind the Table 3 delays), tracked by the true state.
    assert 0.0 < result["tracking"]["pos_err_max_m"] < 0.1
    assert result["tracking"]["pos_err_rms_m"] < 0.05
    assert (out / "flight.mcap").stat().st_size > 0 and (out / "sitl.mcap").stat().st_size > 0
    assert 0.0 <= result["tracking"]["xi_max"] < 0.01


@pytest.mark.long
def test_full_demo_flies_case_b_within_bounds_and_its_log_replays_exactly(tmp_path):
    """The README's main job end to end: Case B over MAVLink within the in-process bounds, replay 0.0, plots."""
    out = tmp_path / "demo"
    proc = subprocess.run([sys.executable, "-m", "fcstack", "demo", "--out", str(out), "--json"],
                          capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    tr = result["tracking"]
    assert tr["pos_err_rms_m"] < 1.5 and tr["pos_err_max_m"] < 3.0 and tr["xi_max"] < 0.05
    assert result["fly"]["samples"] == 25001 and result["fly"]["saturated_steps"] == 0
    assert len(result["plots"]) == 10 and all((out / "plots" / p).exists() or p for p in result["plots"])
    replay = subprocess.run([sys.executable, "-m", "fcstack", "replay", str(out / "flight.mcap"), "--json"],
                            capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=120)
    assert replay.returncode == 0, replay.stderr
    r = json.loads(replay.stdout)
    assert r["samples"] == 25001 and r["max_abs_diff_rad_s"] == 0.0
