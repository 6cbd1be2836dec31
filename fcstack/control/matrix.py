"""Small dense matrices as lists of rows of plain floats, with a fixed order of operations.

Every sum runs left to right by hand: the same bits on every CPU (no BLAS) and every Python (the
built-in ``sum()`` of floats is compensated from Python 3.12 on), so what the controller derives from
these replays exactly anywhere.
"""

from __future__ import annotations

_TAYLOR_TERMS = 24  # for a matrix of norm <= 1/2, the series' remainder is far below a double's rounding


def matmul(a: list[list[float]], b: list[list[float]]) -> list[list[float]]:
    """a b, each entry summed left to right."""
    inner, cols = len(b), len(b[0])
    out = []
    for ai in a:
        row = []
        for j in range(cols):
            acc = 0.0
            for k in range(inner):
                acc += ai[k] * b[k][j]
            row.append(acc)
        out.append(row)
    return out


def expm(m: list[list[float]]) -> list[list[float]]:
    """exp(m) of a small square matrix: scaled to a norm of at most 1/2, a Taylor series, squared back."""
    n = len(m)
    norm = 0.0  # the 1-norm (it only sets the number of squarings)
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(m[i][j])
        norm = max(norm, col)
    squarings = 0
    while norm > 0.5:
        norm /= 2.0
        squarings += 1
    scale = 2.0 ** -squarings
    x = [[v * scale for v in row] for row in m]
    out = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    term = [row[:] for row in out]
    for k in range(1, _TAYLOR_TERMS + 1):
        term = [[v / k for v in row] for row in matmul(term, x)]
        out = [[o + t for o, t in zip(orow, trow)] for orow, trow in zip(out, term)]
    for _ in range(squarings):
        out = matmul(out, out)
    return out
