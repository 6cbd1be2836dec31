"""Real-time scheduling on request: SCHED_FIFO, memory locked, pinned to a core."""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import os

from fcstack.core.errors import InputError

DEFAULT_PRIORITY = 50
# MCL_ONFAULT (Linux 4.4+) locks each page as it is first touched instead of faulting in every mapping at
# once: the loop's pages stay resident after warm-up, without locking hundreds of MB of untouched library
# mappings and thread stacks (about 370 MB for the SITL's imports, against 97 MB in use).
_MCL_CURRENT, _MCL_FUTURE, _MCL_ONFAULT = 1, 2, 4
_GRANT = ("run it as root, or grant the capability (sudo setcap cap_sys_nice,cap_ipc_lock+ep $(readlink -f "
          "$(which python3))), or allow it in /etc/security/limits.conf (@realtime - rtprio 99, "
          "@realtime - memlock unlimited)")


def apply_realtime(priority: int | None, cpu: int | None) -> dict:
    """Pin to ``cpu`` and run at SCHED_FIFO ``priority`` with all memory locked; what was applied.

    One-line ``InputError`` saying what to grant when the process may not."""
    applied: dict = {}
    if cpu is not None:
        if cpu not in os.sched_getaffinity(0):
            raise InputError(f"--cpu {cpu}: not a core this process may use ({sorted(os.sched_getaffinity(0))})")
        os.sched_setaffinity(0, {cpu})
        applied["cpu"] = cpu
    if priority is None:
        return applied
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not lo <= priority <= hi:
        raise InputError(f"--realtime-priority {priority}: must be within {lo}..{hi}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        raise InputError(f"--realtime-priority {priority}: SCHED_FIFO not permitted: {_GRANT}") from None
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if (libc.mlockall(_MCL_CURRENT | _MCL_FUTURE | _MCL_ONFAULT) != 0
            and libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0):  # an older kernel: lock it all
        err = ctypes.get_errno()
        raise InputError(f"--realtime-priority {priority}: cannot lock memory ({os.strerror(err)}): {_GRANT}")
    applied.update(priority=priority, policy="SCHED_FIFO", memory_locked=True)
    return applied


def describe_realtime(applied: dict) -> str:
    """``apply_realtime``'s result for people: "SCHED_FIFO priority 20, memory locked, core 1"."""
    parts = []
    if "priority" in applied:
        parts += [f"{applied['policy']} priority {applied['priority']}", "memory locked"]
    if "cpu" in applied:
        parts.append(f"core {applied['cpu']}")
    return ", ".join(parts)


def realtime_allowed() -> bool:
    """Whether this process may take SCHED_FIFO (root, CAP_SYS_NICE or an rtprio limit)."""
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(os.sched_get_priority_min(os.SCHED_FIFO)))
    except PermissionError:
        return False
    os.sched_setscheduler(0, before[0], before[1])
    return True


@contextlib.contextmanager
def realtime_scheduling(priority: int):
    """SCHED_FIFO at ``priority`` for the body only (a benchmark's measured part), then the policy before."""
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    try:
        yield
    finally:
        os.sched_setscheduler(0, before[0], before[1])
