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
