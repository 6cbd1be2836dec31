"""A flight log as a trace: the controller's 50 Hz internals interpolated to every step."""

from __future__ import annotations

import math

import pytest

from fcstack.app.caselog import CaseLogs
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.logs import read_log
from fcstack.logtrace import trace_from_log
from fcstack.runtime import record
from fcstack.sim.run import run_scenario


def _case_b_log(path, duration_s: float = 3.0) -> None:
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b")
    logs = CaseLogs(str(path), "B", vehicle, gains, sc.source_text, sc.control_hz, sc.mode, sc.trajectory)
    run_scenario(vehicle, gains, sc, duration_s=duration_s, recorder=logs.recorder("B", "quaternion", "improved"))
    logs.close()


def test_internals_between_their_records_are_interpolated_close_to_every_steps_values(tmp_path, monkeypatch):
    _case_b_log(tmp_path / "50hz.mcap")
    monkeypatch.setattr(record, "CONTROL_PERIOD_MS", 0)  # the internals with every step, as format 3 logged them
    _case_b_log(tmp_path / "every-step.mcap")
    sparse, _, _ = trace_from_log(tmp_path / "50hz.mcap")
    full, _, _ = trace_from_log(tmp_path / "every-step.mcap")
    logged = {r.data["time_boot_ms"] for r in read_log(tmp_path / "50hz.mcap", ("/control",)).topic("/control")}
    assert len(sparse.t) == len(full.t) == 751 and len(logged) == 151  # every 5th step of 750, and the first
    assert sparse.pos == full.pos and sparse.cmd == full.cmd  # the 250 Hz channels as they were
    for q in sparse.q_com:
        assert math.sqrt(sum(x * x for x in q)) == pytest.approx(1.0, abs=1e-3)  # 11 mantissa bits where logged
    for name, tolerance in (("q_com", 2e-3), ("omega_com_rad_s", 0.02), ("force_com_n", 0.02)):
        column = name.removesuffix("_rad_s").removesuffix("_n")
        a, b = getattr(sparse, column), getattr(full, column)
        assert all(x is not None for x in a)
        worst = max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb))
        assert worst <= tolerance, (name, worst)
    # xi from interpolated q_com: within what q_com's own 11 mantissa bits make of it, (2 * 2^-11)^2 / 4
    assert max(abs(x - y) for x, y in zip(sparse.xi, full.xi)) <= 1e-6
