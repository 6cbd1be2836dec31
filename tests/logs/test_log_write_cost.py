"""The control loop's cost of logging: write() only enqueues, far below 10 % of a 4 ms period."""

from __future__ import annotations

import timeit

from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, read_log
from fcstack.types import NavSample

NAV = NavSample(4, (1.0, -2.0, -10.0), (0.1, 0.2, -0.3), (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.03))
CONTROL = {f"k{i}": float(i) for i in range(30)} | {
    "e_pos_ned_m": [0.1, 0.2, 0.3],
    "q_err": [1.0, 0.0, 0.0, 0.0],
}
FRAME = bytes(84)
CALLS = 4_000
BUDGET_US = 10.0  # the requirement is 25 us (10 % of 4 ms); a write that costs this much has regressed


def test_write_costs_microseconds_on_the_callers_thread(tmp_path):
    # A long poll keeps the writer thread asleep, so only the caller's own cost is timed.
    w = FlightLogWriter(tmp_path / "cost.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=60.0)
    cost_us = {}
    for name, stmt in {
        "write /nav": lambda: w.write("/nav", 4_000_000, NAV),
        "write /control": lambda: w.write("/control", 4_000_000, CONTROL),
        "write_raw": lambda: w.write_raw("rx", 4_000_000, FRAME),
        "event": lambda: w.event(4_000_000, "info", "tick", n=1),
    }.items():
        best = min(timeit.repeat(stmt, number=CALLS, repeat=3))
        cost_us[name] = best / CALLS * 1e6
    stats = w.close()
    print("per-call cost (us):", {k: round(v, 3) for k, v in cost_us.items()})
    assert stats.dropped == 0 and stats.messages == 4 * 3 * CALLS
    assert max(cost_us.values()) < BUDGET_US, cost_us
    log = read_log(tmp_path / "cost.mcap")
    assert len(log.topic("/nav")) == 3 * CALLS and len(log.raw["rx"]) == 3 * CALLS
