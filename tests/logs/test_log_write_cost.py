"""write() only enqueues on the caller's thread; every call still lands in the file.

The cost per call is a figure of `fcstack bench` (log_write_call_us), not asserted here.
"""

from __future__ import annotations

import timeit

from fcstack.core.types import NavSample
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, read_log

NAV = NavSample(4, (1.0, -2.0, -10.0), (0.1, 0.2, -0.3), (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.03))
CONTROL = {"time_boot_ms": 4, "thrust_com_n": 25.5, "q_com": [1.0, 0.0, 0.0, 0.0]} | {
    k: [0.1, 0.2, 0.3] for k in ("pos_err_m", "vel_com_m_s", "force_com_n", "omega_com_rad_s", "moment_com_n_m")
}
FRAME = bytes(84)
CALLS = 4_000


def test_every_enqueued_call_is_written(tmp_path):
    # A long poll keeps the writer thread asleep, so only the caller's own cost is timed.
    w = FlightLogWriter(tmp_path / "cost.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=60.0)
    for stmt in (
        lambda: w.write("/nav", 4_000_000, NAV),
        lambda: w.write("/control", 4_000_000, CONTROL),
        lambda: w.write_raw("rx", 4_000_000, FRAME),
        lambda: w.event(4_000_000, "info", "tick", n=1),
    ):
        timeit.repeat(stmt, number=CALLS, repeat=3)
    stats = w.close()
    assert stats.dropped == 0 and stats.encode_errors == 0
    own = {t: n for t, n in read_log(tmp_path / "cost.mcap").counts.items() if not t.startswith("/foxglove/")}
    assert sum(own.values()) == 4 * 3 * CALLS
    log = read_log(tmp_path / "cost.mcap")
    assert len(log.topic("/nav")) == 3 * CALLS and len(log.raw["rx"]) == 3 * CALLS
