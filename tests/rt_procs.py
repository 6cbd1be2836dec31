"""Real-time priority for the processes whose timing a test asserts, where the machine allows it."""

from __future__ import annotations

import subprocess
import sys


def _realtime_allowed() -> bool:
    """Whether this machine lets a process take SCHED_FIFO (root with CAP_SYS_NICE, or an rtprio limit)."""
    probe = subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, os.SCHED_FIFO, "
                            "os.sched_param(1))"], capture_output=True, timeout=30)
    return probe.returncode == 0


# A busy machine (the CPU hogs of `pytest --cpu-hog 2`) then delays them by microseconds, not by time slices.
REALTIME_ARGS: tuple[str, ...] = ("--realtime-priority", "20") if _realtime_allowed() else ()
