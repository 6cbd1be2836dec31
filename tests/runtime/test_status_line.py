"""The status line tap: simulated time, position error, samples per second and saturation, at its period."""

from __future__ import annotations

from fcstack.core.types import NavSample, PlantState, Reference
from fcstack.runtime.status import StatusLine


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class _Controller:
    saturated_steps = 0


def test_status_line_shows_time_error_rate_and_saturation():
    clock, lines, ctrl = _Clock(), [], _Controller()
    status = StatusLine(lines.append, ctrl, period_s=0.25, clock=clock)
    ref = Reference(pos_ned_m=(0.0, 0.0, -10.0))
    for i in range(500):  # 2 s at 250 Hz, a quarter of it saturated
        clock.t = (i + 1) / 250.0
        ctrl.saturated_steps += i % 4 == 0
        nav = NavSample(4 * i, (3.0, 4.0, -10.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        status.step(clock.t, nav, ref, (i + 1) / 250.0, (0.0,) * 4)
    assert len(lines) == 8  # every 0.25 s of wall time
    assert "t    2.00 s" in lines[-1] and "samples    250/s" in lines[-1]
    assert "pos err  5.000 m" in lines[-1] and "saturated 25.0 %" in lines[-1]


def test_board_status_line_counts_true_states():
    clock, lines = _Clock(), []
    status = StatusLine(lines.append, None, period_s=0.5, clock=clock)
    state = PlantState((0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3, (0.0,) * 4, (0.0,) * 4)
    for i in range(100):  # 1 s of wall time, 0.4 s simulated
        clock.t = (i + 1) / 100.0
        status.truth(clock.t, 4 * i, (i + 1) * 0.004, state)
        status.event(clock.t, "info", "ignored")
    assert len(lines) == 2
    assert lines[-1] == "t    0.40 s  samples    100/s"
