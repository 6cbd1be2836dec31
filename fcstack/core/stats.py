"""Order statistics for benchmark and run summaries."""

from __future__ import annotations


def percentile(xs, q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = min(len(s) - 1, max(0, round(q / 100.0 * (len(s) - 1))))
    return s[k]
