"""The SITL plant (eqs. 4-13 + second-order motors) against plant.json, and its conservation laws.

Gyroscopic sign: the project's plant applies M = M_a + M_G (the physical sign for eq. 10's spin
directions); the vectors use the paper's M = M_a - M_G. So the project's omega_dot is the vectors'
plus J^-1 (2 M_G), and for the RK4 cases the comparison uses a plant whose derivative is shifted back
by exactly that amount, so the integrator itself is compared stage by stage.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fcstack.config import load_vehicle
from fcstack.control.motors import gyroscopic_moment
from fcstack.core.quat import quat_from_euler, rotation_matrix
from sitl.plant import STATE_SIZE, Plant

VEHICLE = load_vehicle()


def inertia(v) -> np.ndarray:
    return np.array([[v.jxx, 0.0, -v.jxz], [0.0, v.jyy, 0.0], [-v.jxz, 0.0, v.jzz]])


def gyro(v, x) -> np.ndarray:
    speeds = [min(max(s, 0.0), v.omega_max_rad_s) for s in x[13:17]]
    return np.array(gyroscopic_moment(v.rotor_inertia_kg_m2, (x[10], x[11], x[12]), speeds))


def paper_sign_correction(v, x) -> np.ndarray:
    """omega_dot(project) - omega_dot(paper) = J^-1 (2 M_G)."""
    return np.linalg.solve(inertia(v), 2.0 * gyro(v, x))


class PaperSignPlant(Plant):
    """The project's plant with eq. 12's printed sign M = M_a - M_G, for comparison with the vectors."""

    def derivative(self, x, cmd, f_ext=(0.0, 0.0, 0.0), m_ext=(0.0, 0.0, 0.0)):
        xd = super().derivative(x, cmd, f_ext, m_ext)
        corr = paper_sign_correction(self.v, x)
        for k in range(3):
            xd[10 + k] -= corr[k]
        return xd


def close(got, want, tol=1e-12, what=""):
    got, want = np.asarray(got, float), np.asarray(want, float)
    np.testing.assert_array_less(np.abs(got - want), tol * np.maximum(1.0, np.abs(want)) + 1e-300, err_msg=what)


def cases(vectors, kind):
    return [c for c in vectors("plant")["cases"] if c["kind"] == kind]


def test_state_size_and_case_counts(vectors):
    assert STATE_SIZE == 21
    assert len(cases(vectors, "deriv")) == 40
    assert len(cases(vectors, "rk4_step")) == 3


def test_derivative_matches_vectors_after_the_gyroscopic_sign(vectors):
    plant = Plant(VEHICLE)
    for i, c in enumerate(cases(vectors, "deriv")):
        x = c["x"]
        got = np.array(plant.derivative(x, c["Omega_cmd"], tuple(c["F_ext_earth"]), tuple(c["M_ext_body"])))
        want = np.array(c["x_dot"])
        want[10:13] += paper_sign_correction(VEHICLE, x)
        close(got, want, 1e-12, f"case {i} {c['label']}")
        # the same statement on the moments: project M = M_a + M_G + M_ext, vectors M = M_a - M_G + M_ext
        mg = gyro(VEHICLE, x)
        close(mg, c["M_G"], 1e-12, f"case {i} M_G")
        close(np.array(c["M"]) + 2.0 * mg, np.array(c["M_a"]) + mg + np.array(c["M_ext_body"]), 1e-12, f"case {i}")
        close(rotation_matrix(tuple(x[6:10])), c["R"], 1e-12, f"case {i} R")


def test_derivative_equals_vectors_exactly_where_there_is_no_gyroscopic_moment(vectors):
    plant = Plant(VEHICLE)
    zero_mg = [c for c in cases(vectors, "deriv") if not any(c["M_G"])]
    assert len(zero_mg) >= 5
    for c in zero_mg:
        got = plant.derivative(c["x"], c["Omega_cmd"], tuple(c["F_ext_earth"]), tuple(c["M_ext_body"]))
        close(got, c["x_dot"], 1e-12, c["label"])


def test_hover_trim_case_is_an_equilibrium(vectors):
    c = cases(vectors, "deriv")[0]
    xd = Plant(VEHICLE).derivative(c["x"], c["Omega_cmd"])
    assert max(abs(v) for v in xd) < 1e-14


def thrust_direction_scaling(v, xs) -> np.ndarray:
    """Acceleration the project adds at a non-unit stage quaternion: eq. 3 applied to beta gives |beta|^2 R.

    The reference normalizes beta before forming R for the thrust; the project applies eq. 3 to the
    stage state as it is. On the unit sphere (every real state, and k1) the two agree.
    """
    q = np.array(xs[6:10])
    n2 = float(q @ q)
    speeds = [min(max(s, 0.0), v.omega_max_rad_s) for s in xs[13:17]]
    thrust = v.kt * sum(s * s for s in speeds)
    r_unit = np.array(rotation_matrix(tuple(q / math.sqrt(n2))))
    return (n2 - 1.0) * (r_unit @ np.array([0.0, 0.0, -thrust])) / v.mass_kg


def test_rk4_steps_match_vectors_stage_by_stage(vectors):
    plant = PaperSignPlant(VEHICLE)
    for i, c in enumerate(cases(vectors, "rk4_step")):
        x, cmd, dt = c["x"], c["Omega_cmd"], c["dt"]
        f, m = tuple(c["F_ext_earth"]), tuple(c["M_ext_body"])
        close(plant.derivative(x, cmd, f, m), c["k1"], 1e-12, f"case {i} k1")
        for stage, prev, h in (("k2", "k1", dt / 2), ("k3", "k2", dt / 2), ("k4", "k3", dt)):
            xs = [x[k] + h * c[prev][k] for k in range(21)]
            want = np.array(c[stage])
            want[3:6] += thrust_direction_scaling(VEHICLE, xs)
            close(plant.derivative(xs, cmd, f, m), want, 1e-12, f"case {i} {stage}")
        # the two extensions off the unit sphere agree on the step to far below the tolerance
        close(plant.step_array(x, cmd, dt, f, m), c["x_next"], 1e-12, f"case {i} x_next")


def test_rk4_step_of_the_project_plant_differs_only_through_the_gyroscopic_term(vectors):
    """With J_r = 0 both signs agree, so the unmodified plant reproduces a vector with no M_G effect."""
    no_rotor = replace(VEHICLE, rotor_inertia_kg_m2=0.0)
    for i, c in enumerate(cases(vectors, "rk4_step")):
        x, cmd, dt = c["x"], c["Omega_cmd"], c["dt"]
        f, m = tuple(c["F_ext_earth"]), tuple(c["M_ext_body"])
        a = Plant(no_rotor).step_array(x, cmd, dt, f, m)
        b = PaperSignPlant(no_rotor).step_array(x, cmd, dt, f, m)
        assert a == b, f"case {i}"


# --- invariants ---------------------------------------------------------------------------------------


def momentum_and_energy(v, x):
    j = inertia(v)
    w = np.array(x[10:13])
    return np.array(rotation_matrix(tuple(x[6:10]))) @ (j @ w), 0.5 * w @ j @ w


@pytest.mark.parametrize("jxz", [0.0, 0.006])
def test_torque_free_body_conserves_momentum_and_energy(jxz):
    """No rotor speed, no drag: gravity acts on translation only, so R J omega and the energy are constant."""
    v = replace(VEHICLE, cdv=0.0, jxz=jxz)
    plant = Plant(v)
    x = [0.0] * 6 + list(quat_from_euler(0.3, -0.4, 1.0)) + [1.2, -2.5, 0.8] + [0.0] * 8
    cmd = (0.0, 0.0, 0.0, 0.0)
    h0, e0 = momentum_and_energy(v, x)
    for _ in range(10_000):  # 10 s at 1 kHz
        x = plant.step_array(x, cmd, 1e-3)
        assert abs(math.fsum(c * c for c in x[6:10]) - 1.0) < 1e-15
    h, e = momentum_and_energy(v, x)
    assert np.linalg.norm(h - h0) <= 1e-9 * np.linalg.norm(h0)
    assert abs(e - e0) <= 1e-9 * e0
    # and the body fell freely: z = g t^2 / 2
    assert x[2] == pytest.approx(0.5 * v.gravity_m_s2 * 100.0, rel=1e-12)


def test_hover_at_trim_stays_put():
    plant = Plant(VEHICLE)
    om = VEHICLE.hover_omega_rad_s
    x = [1.0, -2.0, -10.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] + [om] * 4 + [0.0] * 4
    x0 = list(x)
    for _ in range(10_000):
        x = plant.step_array(x, (om, om, om, om), 1e-3)
    assert math.dist(x[0:3], x0[0:3]) < 1e-9
    assert max(abs(v) for v in x[3:6] + x[10:13]) < 1e-12
    assert x[6:10] == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-15)


def test_rotor_speeds_are_limited_by_the_step():
    plant = Plant(VEHICLE)
    x = [0.0] * 6 + [1.0, 0.0, 0.0, 0.0] + [0.0] * 3 + [999.9, 0.1, 500.0, 500.0] + [5000.0, -5000.0, 0.0, 0.0]
    y = plant.step_array(x, (2000.0, -100.0, 500.0, 500.0), 1e-3)
    assert y[13] == VEHICLE.omega_max_rad_s and y[17] == 0.0
    assert y[14] == 0.0 and y[18] == 0.0
    assert 0.0 < y[15] < VEHICLE.omega_max_rad_s


def test_motor_model_is_second_order_with_the_configured_wn_and_zeta():
    plant = Plant(VEHICLE)
    x = [0.0] * 6 + [1.0, 0.0, 0.0, 0.0] + [0.0] * 3 + [400.0] * 4 + [0.0] * 4
    xd = plant.derivative(x, (500.0, 400.0, 300.0, 400.0))
    wn2 = VEHICLE.motor_wn_rad_s ** 2
    assert xd[17:21] == pytest.approx([wn2 * 100.0, 0.0, -wn2 * 100.0, 0.0], rel=1e-15)
    x[17] = 10.0
    assert plant.derivative(x, (400.0,) * 4)[17] == pytest.approx(
        -2.0 * VEHICLE.motor_zeta * VEHICLE.motor_wn_rad_s * 10.0, rel=1e-15)
