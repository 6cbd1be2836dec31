"""The pseudo-differentiator of eq. 20: exact first-order-hold discretization, no kick at start, stable."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from fcstack.control.diff import Differentiator


def state_space(wn: float, zeta: float):
    """Eq. 20 as x1' = x2, x2' = wn^2 (u - x1) - 2 zeta wn x2; outputs (x1, x2): x2 is wn^2 s / (...) u."""
    a = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
    b = np.array([[0.0], [wn * wn]])
    return a, b, np.eye(2), np.zeros((2, 1))


def run(d: Differentiator, u: np.ndarray) -> np.ndarray:
    """(x1, x2) after every sample; the first sample starts the filter at rest."""
    out = np.empty((len(u), 2))
    for k, x in enumerate(u):
        dx = d.step([x])
        out[k] = (d.value[0], dx[0])
    return out


SIGNALS = {
    "ramp": lambda t: 0.7 * t,
    "sine": lambda t: np.sin(3.0 * t),
}


@pytest.mark.parametrize("wn, zeta, dt", [(20.0, 0.7, 0.004), (40.0, 0.7, 0.001), (10.0, 1.3, 0.004)])
@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_matches_scipy_lsim_and_cont2discrete(name, wn, zeta, dt):
    t = np.arange(0.0, 2.0, dt)
    u = SIGNALS[name](t)  # both start at u(0) = 0, where "at rest on u" is the zero state
    got = run(Differentiator(1, wn, zeta, dt), u)
    a, b, c, d = state_space(wn, zeta)
    # lsim interpolates the input linearly between samples and integrates exactly: the same hold
    _, y, _ = signal.lsim((a, b, c, d), u, t, interp=True)
    np.testing.assert_allclose(got, y, rtol=0, atol=1e-9 * max(1.0, np.abs(y).max()))
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), dt, method="foh")
    _, yd, _ = signal.dlsim((ad, bd, cd, dd, dt), u)
    np.testing.assert_allclose(got, yd, rtol=0, atol=1e-10 * max(1.0, np.abs(yd).max()))


def test_ramp_derivative_converges_to_the_slope_exactly():
    dt, slope = 0.004, -2.5
    d = Differentiator(3, 20.0, 0.7, dt)
    for k in range(1000):
        t = k * dt
        out = d.step([slope * t + 1.0, 2 * slope * t, -slope * t - 4.0])
    for got, want in zip(out, (slope, 2 * slope, -slope)):
        assert abs(got - want) <= 1e-12 * abs(want)
    # and the filtered value lags by 2 zeta / wn seconds of the ramp, the steady state of eq. 20
    t = 999 * dt
    assert d.value[0] == pytest.approx(slope * t + 1.0 - slope * 2 * 0.7 / 20.0, abs=1e-10)


@pytest.mark.parametrize("u0", [0.0, 1.0, -123.456, 1e4])
def test_no_kick_after_start(u0):
    d = Differentiator(2, 20.0, 0.7, 0.004)
    assert d.step([u0, -u0]) == [0.0, 0.0]  # the first sample starts the filter at rest on it
    for _ in range(500):
        out = d.step([u0, -u0])
        assert max(abs(x) for x in out) <= 1e-12 * max(1.0, abs(u0))
    assert d.value == pytest.approx([u0, -u0], abs=1e-12 * max(1.0, abs(u0)))


def test_explicit_start_with_a_known_derivative():
    d = Differentiator(1, 20.0, 0.7, 0.004)
    d.start([5.0], [0.0])
    assert d.step([5.0])[0] == pytest.approx(0.0, abs=1e-12)
    d.reset()
    assert d.step([-1.0]) == [0.0]  # reset: the next sample restarts at rest
    assert d.value == [-1.0]


def test_stable_and_exact_at_wn_dt_two():
    """wn T = 2: forward Euler of eq. 20 would be unstable here; the exact discretization is not."""
    wn, zeta, dt = 500.0, 0.7, 0.004
    d = Differentiator(1, wn, zeta, dt)
    d.step([0.0])
    out = [d.step([1.0])[0] for _ in range(200)]  # a unit step
    assert all(math.isfinite(x) for x in out)
    assert abs(out[-1]) < 1e-12
    assert d.value[0] == pytest.approx(1.0, abs=1e-12)
    # the decay per sample is exp(-zeta wn T), the continuous pole mapped exactly
    a, b, c, dd = state_space(wn, zeta)
    t = np.arange(201) * dt
    u = np.r_[0.0, np.ones(200)]
    _, y, _ = signal.lsim((a, b, c, dd), u, t, interp=True)
    np.testing.assert_allclose(out, y[1:, 1], rtol=0, atol=1e-9 * np.abs(y[:, 1]).max())


def test_channels_are_independent():
    d3 = Differentiator(3, 20.0, 0.7, 0.004)
    d1 = Differentiator(1, 20.0, 0.7, 0.004)
    for k in range(200):
        t = k * 0.004
        three = d3.step([math.sin(t), 7.0, t * t])
        one = d1.step([t * t])
        assert three[2] == one[0]


def test_coefficients_are_the_same_bits_on_every_machine():
    """Plain IEEE double operations in a fixed order: these bits are what any CPU computes (a BLAS-based
    exponential differs by CPU type in the last bits, and a log flown on one would not replay exactly on
    another). Pinned from the computation itself; accuracy is checked by the tests above."""
    from fcstack.control.diff import _foh_coefficients

    assert [c.hex() for c in _foh_coefficients(60.0, 0.8, 0.004)] == [
        "0x1.f308d38e53b6ep-1", "0x1.af3462b548e29p-9", "-0x1.7afd0ac1550f2p+3", "0x1.51552e8a58622p-1",
        "0x1.1004f990ebb14p-6", "0x1.60cde8a262323p+2", "0x1.1dc129493ae35p-7", "0x1.952c2ce047ec1p+2"]
    assert [c.hex() for c in _foh_coefficients(500.0, 0.7, 0.004)] == [
        "0x1.18dea833d3670p-2", "0x1.666864b9f43b0p-11", "-0x1.55cde6af66ee9p+7", "-0x1.a2482304d1039p-3",
        "0x1.9e5341a37e786p-2", "-0x1.50d612f4ad850p+3", "0x1.48ce1628ae20cp-2", "0x1.6adb47deb1c6bp+7"]


def test_coefficients_match_the_closed_form_of_the_homogeneous_part():
    """phi = exp(A T) of the underdamped second-order system, in closed form, to a few ulps."""
    from fcstack.control.diff import _foh_coefficients

    for wn, zeta, dt in [(60.0, 0.8, 0.004), (500.0, 0.7, 0.004), (5.0, 0.3, 0.001)]:
        wd = wn * math.sqrt(1.0 - zeta * zeta)
        s, c, k = math.sin(wd * dt), math.cos(wd * dt), math.exp(-zeta * wn * dt)
        phi = (k * (c + zeta * wn / wd * s), k * s / wd, -k * wn * wn / wd * s, k * (c - zeta * wn / wd * s))
        got = _foh_coefficients(wn, zeta, dt)[:4]
        for g, e in zip(got, phi):
            assert g == pytest.approx(e, rel=1e-12, abs=1e-15 * max(abs(x) for x in phi))
