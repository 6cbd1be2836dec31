"""Order statistics for benchmark and run summaries."""

from __future__ import annotations


def percentile(xs, q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = min(len(s) - 1, max(0, round(q / 100.0 * (len(s) - 1))))
    return s[k]


class Window:
    """The newest ``size`` values of a stream in a fixed ring (percentiles over them), with the count and the
    maximum over all of it: statistics that cost the same memory after a minute as after a day."""

    __slots__ = ("size", "values", "count", "max", "_i")

    def __init__(self, size: int = 65536) -> None:
        self.size = size
        self.values: list[float] = []
        self.count = 0
        self.max = float("-inf")
        self._i = 0

    def add(self, x: float) -> None:
        if len(self.values) < self.size:
            self.values.append(x)
        else:
            self.values[self._i] = x
            self._i = (self._i + 1) % self.size
        self.count += 1
        if x > self.max:
            self.max = x

    def __len__(self) -> int:
        return self.count

    def percentile(self, q: float) -> float:
        return percentile(self.values, q)
