"""One control period of physics for B vehicles, compiled with numba (optional: ``pip install 'fcstack[fast]'``).

The loop over vehicles and RK4 stages runs in machine code; each vehicle's derivative is
``sitl.plant.rates`` itself, compiled (not a copy), the RK4 sums are ``Plant.step_array``'s in its order,
and the quaternion renormalization and rotor limits are ``sitl.plant.finish_step``, compiled too. numba compiles without fast-math, so every
operation is the IEEE one Python does, one by one: the same doubles as ``Plant`` and ``BatchPlant``
(tests/sitl/test_batch_world.py checks it bit for bit).

``AVAILABLE`` says whether numba is installed; without it ``sitl.batch`` steps the plant in numpy.
"""

from __future__ import annotations

import numpy as np

from sitl.plant import STATE_SIZE, finish_step, rates

try:
    import numba
except ImportError:  # the numpy path stands alone
    numba = None

AVAILABLE = numba is not None


def _advance(x0, cmd, f_ext, m_ext, constants, dt, out):
    """``World.advance``'s substeps for every vehicle: x0 (21, B) -> out (21, B); cmd (4, B) held;
    f_ext, m_ext (substeps, 3, B): each substep's disturbances; constants (18, B): ``Plant.constants``."""
    n_sub, b = f_ext.shape[0], x0.shape[1]
    x = np.empty(STATE_SIZE)
    s = np.empty(STATE_SIZE)
    h = 0.5 * dt
    sixth = dt / 6.0
    for lane in range(b):
        for i in range(STATE_SIZE):
            x[i] = x0[i, lane]
        cs = constants[:, lane]
        con = (cs[0], cs[1], cs[2], cs[3], cs[4], cs[5], cs[6], cs[7], cs[8], cs[9], cs[10], cs[11], cs[12], cs[13],
               cs[14], cs[15], cs[16], cs[17])
        om = cs[7]
        c0, c1, c2, c3 = cmd[0, lane], cmd[1, lane], cmd[2, lane], cmd[3, lane]
        for j in range(n_sub):
            fx, fy, fz = f_ext[j, 0, lane], f_ext[j, 1, lane], f_ext[j, 2, lane]
            mx, my, mz = m_ext[j, 0, lane], m_ext[j, 1, lane], m_ext[j, 2, lane]
            k1 = rates_nb(x, c0, c1, c2, c3, fx, fy, fz, mx, my, mz, con)
            for i in range(STATE_SIZE):
                s[i] = x[i] + h * k1[i]
            k2 = rates_nb(s, c0, c1, c2, c3, fx, fy, fz, mx, my, mz, con)
            for i in range(STATE_SIZE):
                s[i] = x[i] + h * k2[i]
            k3 = rates_nb(s, c0, c1, c2, c3, fx, fy, fz, mx, my, mz, con)
            for i in range(STATE_SIZE):
                s[i] = x[i] + dt * k3[i]
            k4 = rates_nb(s, c0, c1, c2, c3, fx, fy, fz, mx, my, mz, con)
            for i in range(STATE_SIZE):
                x[i] = x[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
            finish_step_nb(x, om)
        for i in range(STATE_SIZE):
            out[i, lane] = x[i]


if AVAILABLE:
    rates_nb = numba.njit(inline="always", cache=True)(rates)
    finish_step_nb = numba.njit(inline="always", cache=True)(finish_step)
    advance = numba.njit(cache=True)(_advance)
else:
    rates_nb = finish_step_nb = advance = None


class PeriodKernel:
    """One vehicle's control period through the compiled ``advance`` (B = 1), for the SITL's world in the air:
    the same doubles as ``Plant.step_array`` substep by substep, in a few microseconds instead of a hundred.
    Buffers are made once; each call copies the 21 states in and out."""

    def __init__(self, constants: tuple[float, ...], substeps: int, dt_s: float):
        self._x0 = np.empty((STATE_SIZE, 1))
        self._out = np.empty((STATE_SIZE, 1))
        self._cmd = np.empty((4, 1))
        self._f = np.zeros((substeps, 3, 1))
        self._m = np.zeros((substeps, 3, 1))
        self._const = np.array(constants, dtype=np.float64).reshape(-1, 1)
        self._dt = dt_s
        self._external_set = False  # _f/_m hold a pulse's values (else zeros)
        # Load (or compile) the machine code now: the first call costs 0.1-3 s, which a real-time board
        # must not spend at its first period after the arm.
        self._x0[:, 0] = 0.0
        self._x0[6, 0] = 1.0
        self._cmd[:, 0] = 0.0
        advance(self._x0, self._cmd, self._f, self._m, self._const, self._dt, self._out)

    def advance(self, x, cmd, external=None) -> list[float]:
        """``x`` after one period of ``cmd``; ``external``: each substep's (force, moment), None for none."""
        self._x0[:, 0] = x
        self._cmd[:, 0] = cmd
        if external is not None:
            f, m = self._f, self._m
            for k, (fk, mk) in enumerate(external):
                f[k, :, 0] = fk
                m[k, :, 0] = mk
            self._external_set = True
        elif self._external_set:
            self._f[:] = 0.0
            self._m[:] = 0.0
            self._external_set = False
        advance(self._x0, self._cmd, self._f, self._m, self._const, self._dt, self._out)
        return self._out[:, 0].tolist()
