"""Order statistics for benchmark and run summaries."""

from __future__ import annotations

from array import array


def percentile(xs, q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = min(len(s) - 1, max(0, round(q / 100.0 * (len(s) - 1))))
    return s[k]


class Window:
    """The newest ``size`` values of a stream in a fixed ring (percentiles over them), with the count and the
    maximum over all of it: statistics that cost the same memory after a minute as after a day. The ring is
    allocated whole at the start (doubles, no float objects), so memory does not grow while it fills."""

    __slots__ = ("size", "_ring", "count", "max", "_i")

    def __init__(self, size: int = 65536) -> None:
        self.size = size
        self._ring = array("d", bytes(8 * size))
        self.count = 0
        self.max = float("-inf")
        self._i = 0

    def add(self, x: float) -> None:
        self._ring[self._i] = x
        self._i += 1
        if self._i == self.size:
            self._i = 0
        self.count += 1
        if x > self.max:
            self.max = x

    @property
    def values(self) -> array:
        """The kept values (the newest ``size``), oldest first once the ring has wrapped."""
        if self.count < self.size:
            return self._ring[: self.count]
        return self._ring[self._i:] + self._ring[: self._i]

    def __len__(self) -> int:
        return self.count

    def percentile(self, q: float) -> float:
        return percentile(self.values, q)
