"""Real-time scheduling on request: what it applies, what it refuses, and that a benchmark's scoped use restores
the policy it found."""

from __future__ import annotations

import os

import pytest

from fcstack.app.realtime import apply_realtime, describe_realtime, realtime_allowed, realtime_scheduling
from fcstack.core.errors import InputError


def test_a_priority_outside_the_fifo_range_is_one_clear_error():
    hi = os.sched_get_priority_max(os.SCHED_FIFO)
    with pytest.raises(InputError, match=rf"--realtime-priority {hi + 1}: must be within"):
        apply_realtime(hi + 1, None)


def test_a_core_this_process_may_not_use_is_refused():
    bad = max(os.sched_getaffinity(0)) + 1000
    with pytest.raises(InputError, match=f"--cpu {bad}: not a core"):
        apply_realtime(None, bad)


def test_scoped_realtime_scheduling_restores_the_policy_it_found():
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    if not realtime_allowed():
        with pytest.raises(PermissionError), realtime_scheduling(1):
            pass
    else:
        with realtime_scheduling(3):
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
            assert os.sched_getparam(0).sched_priority == 3
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_what_was_applied_reads_as_words():
    assert describe_realtime({"priority": 20, "policy": "SCHED_FIFO", "memory_locked": True, "cpu": 1}) == (
        "SCHED_FIFO priority 20, memory locked, core 1")
    assert describe_realtime({"cpu": 0}) == "core 0"
