"""A stop signal that arrives while the loop encodes a log message waits for it: the message is written once,
the writer's lock is free, and close() finishes (cut halfway, the message was written twice or the lock
stayed held and close waited for ever)."""

import signal
import threading

import pytest

from fcstack.core import interrupts
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, read_log

NAV = {"time_boot_ms": 0, "pos_ned_m": (1.0, 2.0, -3.0), "vel_ned_m_s": (0.0, 0.0, 0.0),
       "q_body_to_ned": (1.0, 0.0, 0.0, 0.0), "omega_body_rad_s": (0.0, 0.0, 0.0)}


def test_a_signal_during_idle_work_is_raised_after_the_message_is_written(tmp_path):
    w = FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=600.0, foxglove=False)
    for k in range(3):
        w.write("/nav", 1_000_000 * k, dict(NAV, time_boot_ms=k))
    real_put = w._put
    hits = []

    def put_then_signal(*args, **kwargs):
        real_put(*args, **kwargs)
        if not hits:
            hits.append(1)
            interrupts.handler(signal.SIGINT, None)  # the signal lands between writing and dequeuing

    w._put = put_then_signal
    w._next_flush = float("inf")
    with pytest.raises(KeyboardInterrupt):
        while w.idle_work():
            pass
    assert hits and len(w._queue) == 2  # the message written is off the queue
    assert w._lock.acquire(blocking=False)
    w._lock.release()
    done = threading.Event()
    threading.Thread(target=lambda: (w.close(), done.set()), daemon=True).start()
    assert done.wait(30), "close() did not finish"
    assert [r.data["time_boot_ms"] for r in read_log(tmp_path / "a.mcap").topic("/nav")] == [0, 1, 2]
