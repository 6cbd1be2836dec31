"""Log size per flight minute, writer-thread cost and loop jitter (run by hand, not by pytest).

cd /work/main && /tmp/venv/bin/python tests/logs/bench_log.py
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from fcstack.core.types import NavSample  # noqa: E402
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter  # noqa: E402

RATE_HZ = 250


class _Sink:
    def write(self, data):
        return len(data)


def _tick_messages(i: int, board, companion):
    """One control period's log traffic: nav, motor_cmd, ~40 controller numbers, raw rx and tx."""
    t = i / RATE_HZ
    s, c = math.sin(t), math.cos(t)
    nav = NavSample(
        4 * i,
        (s * 5, c * 5, -10 + 0.1 * s),
        (c * 5, -s * 5, 0.1 * c),
        (c, 0.01 * s, 0.02 * s, s),
        (0.01 * s, 0.02 * c, 0.5 * s),
    )
    omega = (600 + 10 * s, 600 - 10 * s, 600 + 5 * c, 600 - 5 * c)
    cmd = {"time_boot_ms": 4 * i, "omega_rad_s": omega, "saturated": False}
    control = {f"k{j}": s * j + c / (j + 1) for j in range(25)}
    control |= {
        "e_pos_ned_m": [0.1 * s, 0.1 * c, 0.01 * s],
        "e_vel_ned_m_s": [0.2 * s, 0.2 * c, 0.0],
        "q_cmd": [c, 0.01, 0.02, s],
        "omega_cmd_rad_s": [0.1 * s, 0.2 * c, 0.3 * s],
        "thrust_n": 25.5 + s,
    }
    rx = [
        board.attitude_quaternion_encode(4 * i, *nav.q_body_to_ned, *nav.omega_body_rad_s, [0.0] * 4).pack(
            board
        ),
        board.local_position_ned_encode(4 * i, *nav.pos_ned_m, *nav.vel_ned_m_s).pack(board),
    ]
    tx = companion.actuator_output_status_encode(4000 * i, 0b1111, list(omega) + [0.0] * 28).pack(companion)
    return nav, cmd, control, rx, tx


def _links():
    return mavlink2.MAVLink(_Sink(), srcSystem=1, srcComponent=1), mavlink2.MAVLink(
        _Sink(), srcSystem=1, srcComponent=191
    )


def log_size_per_minute(folder: Path, float_digits: int | None = None) -> None:
    board, companion = _links()
    path = folder / f"size-{float_digits}.mcap"
    ticks = 60 * RATE_HZ
    batch = int(RATE_HZ * 0.25)  # one flush interval of traffic per chunk, as in a real-time flight
    w = FlightLogWriter(
        path, time_base=TIME_BASE_LOCKSTEP, flush_interval_s=0.0, poll_s=0.005, float_digits=float_digits
    )
    items = [_tick_messages(i, board, companion) for i in range(ticks)]  # built first: chunks stay whole
    raw_bytes = 0
    for start in range(0, ticks, batch):
        for i in range(start, min(ticks, start + batch)):
            nav, cmd, control, rx, tx = items[i]
            t = 4_000_000 * i
            w.write("/nav", t, nav)
            w.write("/motor_cmd", t, cmd)
            w.write("/control", t, control)
            for frame in rx:
                w.write_raw("rx", t, frame)
            w.write_raw("tx", t, tx)
            raw_bytes += sum(map(len, rx)) + len(tx)
        time.sleep(0.03)
    stats = w.close()
    print(
        f"size per flight minute at {RATE_HZ} Hz (nav + motor_cmd + control[{len(control)} keys, "
        f"{25 + 3 + 3 + 4 + 3 + 1} numbers] + raw rx/tx, {raw_bytes / ticks:.0f} raw B/tick), zstd chunks "
        f"of 0.25 s, float_digits={float_digits}: {stats.size_bytes / 1e6:.2f} MB ({stats.messages} messages)"
    )


def writer_thread_cost(folder: Path) -> None:
    board, companion = _links()
    ticks = 20 * RATE_HZ
    items = [_tick_messages(i, board, companion) for i in range(ticks)]
    w = FlightLogWriter(folder / "cost.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=600.0)
    for i, (nav, cmd, control, rx, tx) in enumerate(items):
        t = 4_000_000 * i
        w.write("/nav", t, nav)
        w.write("/motor_cmd", t, cmd)
        w.write("/control", t, control)
        for frame in rx:
            w.write_raw("rx", t, frame)
        w.write_raw("tx", t, tx)
    start = time.perf_counter()
    stats = w.close()
    spent = time.perf_counter() - start
    print(
        f"writer thread: {spent / stats.messages * 1e6:.1f} us per message (encode, chunk, zstd, write), "
        f"{spent / ticks * 1e6:.0f} us per 250 Hz tick = {spent / ticks * RATE_HZ * 100:.1f} % of one core"
    )


def loop_jitter(folder: Path, with_log: bool, seconds: float = 5.0) -> None:
    board, companion = _links()
    path = folder / f"jitter-{time.monotonic_ns()}.mcap"
    w = FlightLogWriter(path, time_base=TIME_BASE_LOCKSTEP) if with_log else None
    period = 1.0 / RATE_HZ
    late = []
    deadline = time.perf_counter() + period
    for i in range(int(seconds * RATE_HZ)):
        nav, cmd, control, rx, tx = _tick_messages(i, board, companion)  # stands in for the loop's own work
        if w is not None:
            t = 4_000_000 * i
            w.write("/nav", t, nav)
            w.write("/motor_cmd", t, cmd)
            w.write("/control", t, control)
            for frame in rx:
                w.write_raw("rx", t, frame)
            w.write_raw("tx", t, tx)
        while (now := time.perf_counter()) < deadline:
            time.sleep(max(0.0, deadline - now - 0.0002))
        late.append(now - deadline)
        deadline += period
    if w is not None:
        w.close()
    late.sort()
    print(
        f"250 Hz loop wake-up lateness {'with' if with_log else 'without'} logging: "
        f"p50 {late[len(late) // 2] * 1e6:.0f} us, p99 {late[int(len(late) * 0.99)] * 1e6:.0f} us, "
        f"max {late[-1] * 1e6:.0f} us"
    )


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        log_size_per_minute(folder)
        log_size_per_minute(folder, float_digits=9)
        writer_thread_cost(folder)
        loop_jitter(folder, with_log=False)
        loop_jitter(folder, with_log=True)
