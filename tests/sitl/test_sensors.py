"""The SITL navigation unit: whole-period delays, exact truth with noise off, seeded noise of the set size."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest

from fcstack.config import load_scenario
from fcstack.core.quat import qconj, qmul
from fcstack.core.types import PlantState
from sitl.sensors import NavSensor

HOVER = resources.files("fcstack.data").joinpath("scenarios/hover.toml").read_text()


def scenario(tmp_path, extra: str = "", name: str = "s.toml"):
    p = tmp_path / name
    p.write_text(HOVER + "\n" + extra)
    return load_scenario(p)


def state(k: int) -> PlantState:
    """A distinct, recognisable true state for tick k."""
    q = (math.cos(0.01 * k), math.sin(0.01 * k), 0.0, 0.0)
    return PlantState.from_array([k, 10 + k, 20 + k, 0.1 * k, 0.2 * k, 0.3 * k, *q, 0.01 * k, 0.02 * k, 0.03 * k]
                                 + [0.0] * 8)


X0 = state(0)


@pytest.mark.parametrize("hz", [250, 500])
def test_delays_are_whole_control_periods(tmp_path, hz):
    sc = scenario(tmp_path, f"[rates]\ncontrol_hz = {hz}\nphysics_hz = 1000\n"
                            "[delays_s]\nposition = 0.5\nvelocity = 0.2\nattitude = 0.1\nrate = 0.02\n")
    n_pos, n_vel, n_att, n_rate = (round(d * hz) for d in (0.5, 0.2, 0.1, 0.02))
    assert (n_pos, n_vel, n_att, n_rate) == (hz // 2, hz // 5, hz // 10, hz // 50)
    sensor = NavSensor(sc, X0)
    for k in range(1, 2 * n_pos):
        sensor.record(state(k))
        pos, vel, q, w = sensor.measure()
        # before t = 0 the delay line holds the initial state
        assert pos == state(max(0, k - n_pos)).pos_ned_m, k
        assert vel == state(max(0, k - n_vel)).vel_ned_m_s, k
        assert q == state(max(0, k - n_att)).q_body_to_ned, k
        assert w == state(max(0, k - n_rate)).omega_body_rad_s, k


def test_no_delay_gives_the_current_state(tmp_path):
    sensor = NavSensor(scenario(tmp_path), X0)
    assert sensor.measure() == (tuple(X0.pos_ned_m), tuple(X0.vel_ned_m_s), tuple(X0.q_body_to_ned), tuple(X0.omega_body_rad_s))
    for k in range(1, 5):
        x = state(k)
        sensor.record(x)
        assert sensor.measure() == (x.pos_ned_m, x.vel_ned_m_s, x.q_body_to_ned, x.omega_body_rad_s)


def test_noise_off_is_exact_truth_even_with_sigmas_set(tmp_path):
    sc = scenario(tmp_path, "[noise]\nenabled = false\nhorizontal_m = 5.0\nrate_rad_s = 1.0\n")
    sensor = NavSensor(sc, X0)
    for k in range(1, 50):
        x = state(k)
        sensor.record(x)
        assert sensor.measure() == (x.pos_ned_m, x.vel_ned_m_s, x.q_body_to_ned, x.omega_body_rad_s)


def noise_samples(sc, n: int) -> np.ndarray:
    """n measurements of a constant true state, as errors: pos(3), vel(3), attitude(3, body rad), rate(3)."""
    sensor = NavSensor(sc, X0)
    q0 = tuple(X0.q_body_to_ned)
    out = np.empty((n, 12))
    for k in range(n):
        sensor.record(X0)
        pos, vel, q, w = sensor.measure()
        e = qmul(qconj(q0), q)
        out[k, 0:3] = np.subtract(pos, X0.pos_ned_m)
        out[k, 3:6] = np.subtract(vel, X0.vel_ned_m_s)
        out[k, 6:9] = [2.0 * e[1] / e[0], 2.0 * e[2] / e[0], 2.0 * e[3] / e[0]]
        out[k, 9:12] = np.subtract(w, X0.omega_body_rad_s)
    return out


WHITE = ("[noise]\nenabled = true\nseed = {seed}\nposition_tau_s = 0.0\nvelocity_tau_s = 0.0\n"
         "attitude_tau_s = 0.0\nrate_tau_s = 0.0\n")


def test_noise_is_seeded(tmp_path):
    a = noise_samples(scenario(tmp_path, WHITE.format(seed=3), "a.toml"), 200)
    b = noise_samples(scenario(tmp_path, WHITE.format(seed=3), "b.toml"), 200)
    c = noise_samples(scenario(tmp_path, WHITE.format(seed=4), "c.toml"), 200)
    assert np.array_equal(a, b)
    assert not np.any(a == c)
    default = scenario(tmp_path, "[noise]\nenabled = true\nseed = 3\n", "d.toml")
    assert np.array_equal(noise_samples(default, 100), noise_samples(default, 100))


def test_white_noise_has_the_configured_sigma(tmp_path):
    sc = scenario(tmp_path, WHITE.format(seed=11))
    n = sc.noise
    want = [n.horizontal_m, n.horizontal_m, n.vertical_m] + [n.velocity_m_s] * 3 + \
        [n.roll_pitch_rad, n.roll_pitch_rad, n.yaw_rad] + [n.rate_rad_s] * 3
    s = noise_samples(sc, 20_000)
    np.testing.assert_allclose(s.std(axis=0), want, rtol=0.03)
    assert np.all(np.abs(s.mean(axis=0)) < 0.03 * np.array(want))
    # white: successive samples are uncorrelated
    lag1 = [np.corrcoef(s[:-1, i], s[1:, i])[0, 1] for i in range(12)]
    assert max(abs(r) for r in lag1) < 0.05


def test_gauss_markov_noise_has_the_configured_sigma_and_correlation(tmp_path):
    tau, hz = 0.2, 250
    sc = scenario(tmp_path, f"[noise]\nenabled = true\nseed = 5\nvelocity_tau_s = {tau}\nvelocity_m_s = 0.5\n")
    s = noise_samples(sc, 40_000)[:, 3:6]
    phi = math.exp(-1.0 / (hz * tau))
    for i in range(3):
        assert np.corrcoef(s[:-1, i], s[1:, i])[0, 1] == pytest.approx(phi, abs=0.01)
    np.testing.assert_allclose(s.std(axis=0), 0.5, rtol=0.1)


def test_zero_sigma_channel_stays_exact(tmp_path):
    sc = scenario(tmp_path, "[noise]\nenabled = true\nseed = 1\nhorizontal_m = 0.0\nvertical_m = 0.0\n")
    s = noise_samples(sc, 100)
    assert np.all(s[:, 0:3] == 0.0)
    assert np.all(s[:, 3:6] != 0.0)
