"""Bounded statistics: a fixed ring of the newest values, with the count and maximum over the whole stream."""

from __future__ import annotations

import math
import tracemalloc

from hypothesis import given
from hypothesis import strategies as st

from fcstack.core.stats import Window, percentile


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=50), st.integers(1, 12))
def test_the_window_keeps_the_newest_values_in_order_and_the_maximum_of_all(xs, size):
    w = Window(size)
    for x in xs:
        w.add(x)
    assert list(w.values) == xs[-size:] if xs else list(w.values) == []
    assert len(w) == len(xs)
    assert w.max == (max(xs) if xs else -math.inf)


def test_percentiles_are_nearest_rank_over_the_kept_values():
    w = Window(100)
    for x in range(1000):
        w.add(float(x))
    assert w.percentile(0) == 900.0 and w.percentile(100) == 999.0 and w.percentile(50) in (949.0, 950.0)
    assert math.isnan(percentile([], 50))


def test_filling_the_window_allocates_nothing():
    w = Window(20000)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(50000):
            w.add(i * 1e-6)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert grown < 4096, grown  # a list of 20000 floats would be about 640 kB
