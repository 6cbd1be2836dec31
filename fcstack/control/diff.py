"""The second-order pseudo-differentiator of eq. 20, discretized exactly for the control period.

G_d(s) = wn^2 s / (s^2 + 2 zeta wn s + wn^2). Its state (x1, x2) is a filtered copy of the input and
its derivative. The input is taken as piecewise linear between samples (first-order hold), and the
state update is the exact solution of the linear ODE over one period, so the discretization adds no
error of its own: unlike forward Euler it is stable for any wn T and has no extra sample of lag.

The matrix exponential is ``fcstack.control.matrix.expm``, plain Python floats in a fixed order of
operations, not ``scipy.linalg.expm``: that one multiplies through the BLAS, whose kernels differ by
CPU type in the last bits, and those bits reach every motor command. Plain IEEE double operations
give the same coefficients on every machine, so a log replays exactly on a computer of another kind.
"""

from __future__ import annotations

from fcstack.control.matrix import expm


def _foh_coefficients(wn: float, zeta: float, dt: float) -> tuple[float, ...]:
    # Augmented state (x1, x2, u, u_dot) with u_dot constant over the period, in the scaled variables
    # (x1, x2 / wn, u, u_dot / wn): every entry is then of the order of wn dt, so the exponential
    # needs few squarings (each one doubles the rounding error) even where wn dt is large.
    w = wn * dt
    m = [[0.0, w, 0.0, 0.0],
         [-w, -2.0 * zeta * w, w, 0.0],
         [0.0, 0.0, 0.0, w],
         [0.0, 0.0, 0.0, 0.0]]
    scale = (1.0, wn, 1.0, wn)
    e = [[v * scale[i] / scale[j] for j, v in enumerate(row)] for i, row in enumerate(expm(m))]
    phi = (e[0][0], e[0][1], e[1][0], e[1][1])
    g0 = (e[0][2] - e[0][3] / dt, e[1][2] - e[1][3] / dt)  # weight of the previous input
    g1 = (e[0][3] / dt, e[1][3] / dt)  # weight of the new input
    return (*phi, *g0, *g1)


class Differentiator:
    """n independent channels of eq. 20. ``step(u)`` returns the derivative estimates (a list, reused)."""

    __slots__ = ("n", "_c", "_x1", "_x2", "_u", "_started")

    def __init__(self, n: int, wn_rad_s: float, zeta: float, dt_s: float):
        self.n = n
        self._c = _foh_coefficients(wn_rad_s, zeta, dt_s)
        self._x1 = [0.0] * n
        self._x2 = [0.0] * n
        self._u = [0.0] * n
        self._started = False

    def reset(self) -> None:
        self._started = False

    def retune(self, wn_rad_s: float, zeta: float, dt_s: float) -> None:
        """New bandwidth and damping from the next step on; the state (filtered input, derivative) is kept."""
        self._c = _foh_coefficients(wn_rad_s, zeta, dt_s)

    def start(self, u, u_dot=None) -> None:
        """Start at rest on u (or with the known derivative u_dot), so that t = 0 gives no kick."""
        for i in range(self.n):
            self._x1[i] = u[i]
            self._x2[i] = 0.0 if u_dot is None else u_dot[i]
            self._u[i] = u[i]
        self._started = True

    def step(self, u, periods: int = 1) -> list[float]:
        """Advance to the new input u, ``periods`` control periods after the last one (more than one when
        samples were lost: the input is then taken as linear across the gap, still exactly)."""
        if not self._started:
            self.start(u)
            return self._x2
        p00, p01, p10, p11, g00, g01, g10, g11 = self._c
        x1, x2, up = self._x1, self._x2, self._u
        if periods == 1:  # every step but those after a lost sample: the loop below, unrolled for k = 1
            for i in range(self.n):
                a, b, u0, u1 = x1[i], x2[i], up[i], u[i]
                x1[i] = p00 * a + p01 * b + g00 * u0 + g10 * u1
                x2[i] = p10 * a + p11 * b + g01 * u0 + g11 * u1
                up[i] = u1
            return x2
        for i in range(self.n):
            a, b, u0, u_end = x1[i], x2[i], up[i], u[i]
            for k in range(1, periods + 1):
                u1 = u_end if k == periods else u0 + (u_end - up[i]) / periods
                a, b = p00 * a + p01 * b + g00 * u0 + g10 * u1, p10 * a + p11 * b + g01 * u0 + g11 * u1
                u0 = u1
            x1[i], x2[i], up[i] = a, b, u_end
        return x2

    @property
    def value(self) -> list[float]:
        """The filtered input x1."""
        return self._x1
