"""Shared by the control tests: a stand-in differentiator, a scaled closeness check, vector cases."""

from __future__ import annotations

import numpy as np

DT = 1.0 / 250.0


class FixedDerivative:
    """Stands in for the pseudo-differentiator so that the nominal derivative is a known input."""

    def __init__(self, value):
        self.value = list(value)

    def step(self, u, periods=1):
        return self.value

    def reset(self):
        pass


def close(got, want, tol=1e-12, what=""):
    """Absolute tolerance ``tol`` scaled by max(1, |want|)."""
    got, want = np.asarray(got, float), np.asarray(want, float)
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(got, want, rtol=0, atol=tol * scale, err_msg=what)


def cases(vectors, kind):
    return [c for c in vectors("gains")["cases"] if c["kind"] == kind]
