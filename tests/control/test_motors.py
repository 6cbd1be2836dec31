"""Motor allocation (eqs. 10, 11, 43) against allocation.json, the gyroscopic sign, and saturation."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fcstack.config import load_vehicle
from fcstack.control.motors import (
    MotorAllocation,
    allocation_inverse,
    allocation_matrix,
    gyroscopic_moment,
    rotor_wrench,
)
from sitl.plant import Plant

VEHICLE = load_vehicle()
W_MAX = VEHICLE.omega_max_rad_s ** 2


def close(got, want, tol=1e-12, what=""):
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=tol, atol=tol, err_msg=what)


def cases(vectors, kind):
    return [c for c in vectors("allocation")["cases"] if c["kind"] == kind]


def achieved(omega) -> np.ndarray:
    """(Mx, My, Mz, T) that the rotor speeds produce (eq. 10)."""
    m, t = rotor_wrench(VEHICLE, omega)
    return np.array([*m, t])


def test_vehicle_matches_the_vector_parameters(vectors):
    p = vectors("allocation")["params"]
    v = VEHICLE
    assert (v.mass_kg, v.gravity_m_s2, v.kt, v.kd, v.diagonal_m) == (p["m"], p["g"], p["kt"], p["kd"], p["dr"])
    assert (v.rotor_inertia_kg_m2, v.cdv, v.omega_max_rad_s) == (p["Jr"], p["CDv"], p["Om_max"])
    assert (v.jxx, v.jyy, v.jzz, v.jxz) == (p["Jxx"], p["Jyy"], p["Jzz"], p["Jxz"])
    assert (v.motor_zeta, v.motor_wn_rad_s) == (p["zeta_m"], p["wn_m"])


def test_allocation_matrix_and_inverse(vectors):
    d = vectors("allocation")
    lm, li = np.array(allocation_matrix(VEHICLE)), np.array(allocation_inverse(VEHICLE))
    for got, want in ((lm, d["L"]), (li, d["L_inv"])):
        want = np.array(want)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    np.testing.assert_allclose(lm @ li, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(li @ lm, np.eye(4), atol=1e-12)


def test_hover_trim(vectors):
    h = vectors("allocation")["hover"]
    assert abs(VEHICLE.hover_omega_rad_s - 492.6166) < 5e-5
    close(VEHICLE.hover_omega_rad_s, h["Omega_hover"])
    close(achieved([VEHICLE.hover_omega_rad_s] * 4), h["L_times_Omega2_hover"], 1e-12)
    out = MotorAllocation(VEHICLE).allocate((0.0, 0.0, 0.0), h["T_hover"], (0.0, 0.0, 0.0), [0.0] * 4)
    close(out, [h["Omega_hover"]] * 4)


def test_allocation_cases_without_gyroscopic_term(vectors):
    li = np.array(allocation_inverse(VEHICLE))
    for i, c in enumerate(cases(vectors, "allocation")):
        w2 = np.array(c["Omega2"])
        close(li @ np.array([*c["M_com"], c["T_com"]]), w2, 1e-12, f"case {i}")
        alloc = MotorAllocation(VEHICLE)
        # omega_body = 0 makes M_G = 0 whatever the previous rotor speeds
        out = alloc.allocate(tuple(c["M_com"]), c["T_com"], (0.0, 0.0, 0.0), [500.0, 510.0, 520.0, 530.0])
        inside = not c["any_negative"] and w2.max() <= W_MAX
        assert alloc.saturated == (not inside), f"case {i}"
        if inside:
            close(out, np.sqrt(w2), 1e-12, f"case {i}")
            close(out, c["Omega_ref_clipped"], 1e-12, f"case {i}")
        else:
            assert all(0.0 <= x <= VEHICLE.omega_max_rad_s for x in out)


def test_saturated_vector_case_keeps_roll_and_raises_thrust(vectors):
    """1.5 N m of roll at 5 N asks for negative Omega^2: the roll moment fits beside more thrust, so it is kept
    and the thrust rises just enough for the low motors to reach 0."""
    c = next(c for c in cases(vectors, "allocation") if c["any_negative"])
    alloc = MotorAllocation(VEHICLE)
    out = alloc.allocate(tuple(c["M_com"]), c["T_com"], (0.0, 0.0, 0.0), [0.0] * 4)
    got = achieved(out)
    close(got[:3], c["M_com"], 1e-12)
    assert got[3] > c["T_com"]
    close(min(out), 0.0, 1e-6)
    assert alloc.cut == [False, False, True] and alloc.cut_counts == [0, 0, 1]


def test_gyroscopic_moment_eq11(vectors):
    jr = VEHICLE.rotor_inertia_kg_m2
    for i, c in enumerate(cases(vectors, "gyro")):
        close(gyroscopic_moment(jr, tuple(c["omega"]), c["Omega"]), c["M_G"], 1e-12, f"case {i}")
        m_a, t = rotor_wrench(VEHICLE, c["Omega"])
        close(m_a, c["M_a"], 1e-12, f"case {i}")
        close(t, c["T"], 1e-12, f"case {i}")
        # the vectors' plant moment is the paper's M_a - M_G; the project's plant uses M_a + M_G
        close(np.array(c["M_a"]) - np.array(c["M_G"]), c["M_plant"], 1e-12, f"case {i}")


def test_allocation_subtracts_gyroscopic_moment_of_previous_rotor_speeds(vectors):
    """Project sign: Omega^2 = L^-1 (M_com - M_G, T), because the plant applies M = M_a + M_G."""
    li = np.array(allocation_inverse(VEHICLE))
    jr = VEHICLE.rotor_inertia_kg_m2
    for i, c in enumerate(cases(vectors, "gyro")):
        m_com, t_com = (0.05, -0.08, 0.01), 26.0
        mg = np.array(c["M_G"])
        out = MotorAllocation(VEHICLE).allocate(m_com, t_com, tuple(c["omega"]), c["Omega"])
        close(np.square(out), li @ np.array([*(np.array(m_com) - mg), t_com]), 1e-12, f"case {i}")
        close(achieved(out), [*(np.array(m_com) - mg), t_com], 1e-12, f"case {i}")
        assert np.allclose(gyroscopic_moment(jr, tuple(c["omega"]), c["Omega"]), mg, rtol=0, atol=1e-15)


def test_allocation_and_plant_together_deliver_the_commanded_moment():
    """With the rotors at the allocated speeds, the plant's total body moment is M_com."""
    plant = Plant(VEHICLE)
    omega_body = (0.7, -1.3, 0.4)
    m_com, t_com = (0.1, -0.05, 0.02), 27.0
    speeds = [VEHICLE.hover_omega_rad_s] * 4
    for _ in range(6):  # M_G depends on the speeds the allocation produces: iterate to the fixed point
        speeds = list(MotorAllocation(VEHICLE).allocate(m_com, t_com, omega_body, speeds))
    x = [0.0] * 6 + [1.0, 0.0, 0.0, 0.0] + list(omega_body) + speeds + [0.0] * 4
    wdot = plant.derivative(x, speeds)[10:13]
    j = np.diag([VEHICLE.jxx, VEHICLE.jyy, VEHICLE.jzz])
    w = np.array(omega_body)
    close(j @ np.array(wdot) + np.cross(w, j @ w), m_com, 1e-12)


# --- saturation -----------------------------------------------------------------------------------------

anything = st.floats(allow_nan=True, allow_infinity=True)
plausible = st.floats(-5.0, 5.0)


@given(st.tuples(anything, anything, anything), anything, st.tuples(plausible, plausible, plausible))
def test_output_always_finite_and_in_range(m_com, t_com, omega_body):
    alloc = MotorAllocation(VEHICLE)
    out = alloc.allocate(m_com, t_com, omega_body, [VEHICLE.hover_omega_rad_s] * 4)
    assert all(math.isfinite(x) and 0.0 <= x <= VEHICLE.omega_max_rad_s for x in out), (m_com, t_com, out)


# log-uniform magnitudes, so that the overflow region near 1e303-1e308 is actually visited
huge = st.builds(lambda m, e: m * 10.0 ** e, st.floats(-9.99, 9.99), st.integers(0, 307))


@given(st.tuples(huge, huge, huge), huge.map(abs))
@example((4e303, 4e303, 0.0), 20.0)
def test_output_finite_for_huge_finite_commands(m_com, t_com):
    out = MotorAllocation(VEHICLE).allocate(m_com, t_com, (0.0, 0.0, 0.0), [0.0] * 4)
    assert all(math.isfinite(x) and 0.0 <= x <= VEHICLE.omega_max_rad_s for x in out), (m_com, t_com, out)


@given(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-0.3, 0.3)), st.floats(0.0, 110.0),
       st.tuples(plausible, plausible, plausible))
def test_unsaturated_equals_exact_inverse(m_com, t_com, omega_body):
    li = np.array(allocation_inverse(VEHICLE))
    prev = [480.0, 500.0, 505.0, 490.0]
    mg = np.array(gyroscopic_moment(VEHICLE.rotor_inertia_kg_m2, omega_body, prev))
    w2 = li @ np.array([*(np.array(m_com) - mg), t_com])
    alloc = MotorAllocation(VEHICLE)
    out = alloc.allocate(m_com, t_com, omega_body, prev)
    if w2.min() >= 0.0 and w2.max() <= W_MAX:
        assert not alloc.saturated
        close(out, np.sqrt(w2), 1e-12)
    else:
        assert alloc.saturated


# Attitude-first desaturation: roll/pitch first, then yaw, then thrust (PX4's mixer order).

K4 = 4.0 * math.sqrt(2.0) / 4.0 * VEHICLE.diagonal_m * VEHICLE.kt  # N m per unit of per-motor Omega^2
KD4 = 4.0 * VEHICLE.kd
MARGIN = 1e-7 * W_MAX  # keep the property tests off the exact feasibility boundary


def per_motor(mx, my, mz, t):
    """L^-1 (M, T): Omega^2 per motor, written out from eq. 10's sign pattern (not the allocation's code)."""
    return np.array(allocation_inverse(VEHICLE)) @ np.array([mx, my, mz, t])


def span(w) -> float:
    return float(np.max(w) - np.min(w))


moments = st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(-1.5, 1.5))
speeds = st.tuples(*[st.floats(0.0, VEHICLE.omega_max_rad_s)] * 4)


@given(moments, st.floats(0.0, 120.0), st.tuples(plausible, plausible, plausible), speeds)
@example((1.5, 0.0, 0.0), 5.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
@example((0.0, 0.0, 1.2), 100.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
@example((8.0, -6.0, 0.5), 60.0, (1.0, -2.0, 0.5), (900.0, 100.0, 500.0, 700.0))
def test_desaturation_priorities(m_com, t_com, omega_body, prev):
    """Roll/pitch exact whenever some thrust lets them fit; yaw exact whenever it fits beside them; thrust
    exact whenever everything fits; what is cut keeps its direction and only shrinks; motors in range."""
    mg = np.array(gyroscopic_moment(VEHICLE.rotor_inertia_kg_m2, omega_body, prev))
    want = np.array([m_com[0] - mg[0], m_com[1] - mg[1], m_com[2] - mg[2], t_com])  # what the rotors must give
    alloc = MotorAllocation(VEHICLE)
    out = alloc.allocate(m_com, t_com, omega_body, prev)
    assert all(math.isfinite(x) and 0.0 <= x <= VEHICLE.omega_max_rad_s for x in out)
    got = achieved(out)
    tol_m = 1e-9 * K4 * W_MAX
    rp_span = span(per_motor(want[0], want[1], 0.0, 0.0))
    if rp_span <= W_MAX - MARGIN:
        close(got[:2], want[:2], tol_m, "roll/pitch feasible but not delivered")
        assert not alloc.cut[0]
        att_span = span(per_motor(*want[:3], 0.0))
        if att_span <= W_MAX - MARGIN:
            close(got[2], want[2], tol_m)
            assert not alloc.cut[1]
            fits = (per_motor(*want) >= 0.0).all() and (per_motor(*want) <= W_MAX).all()
            if fits:
                close(got[3], t_com, 1e-9 * t_com)
                assert not alloc.saturated
        elif att_span >= W_MAX + MARGIN:
            assert alloc.cut[1] and 0.0 <= got[2] / want[2] < 1.0
            close(span(np.square(out)), W_MAX, 1e-6)  # yaw uses every bit of span left
    elif rp_span >= W_MAX + MARGIN:
        assert alloc.cut[0]
        s = np.dot(got[:2], want[:2]) / np.dot(want[:2], want[:2])
        assert 0.0 < s < 1.0
        close(got[:2], s * want[:2], tol_m)  # direction kept
        close(s, W_MAX / rp_span, 1e-9)  # scaled only as far as needed
    assert alloc.saturated == any(alloc.cut)
    assert alloc.cut_counts == [int(c) for c in alloc.cut]


def lexicographic_oracle(rp, yaw, t_com):
    """(s_rp, s_yaw, t) by three linear programs: max s_rp; then max s_yaw; then t nearest t_com."""
    from scipy.optimize import linprog

    a_ub = np.vstack([np.column_stack([rp, yaw, np.ones(4)]), -np.column_stack([rp, yaw, np.ones(4)])])
    b_ub = np.concatenate([np.full(4, W_MAX), np.zeros(4)])
    free = (None, None)
    r1 = linprog([-1.0, 0.0, 0.0], a_ub, b_ub, bounds=[(0, 1), (0, 1), free])
    s1 = r1.x[0] - 1e-9
    r2 = linprog([0.0, -1.0, 0.0], a_ub, b_ub, bounds=[(s1, 1), (0, 1), free])
    s2 = r2.x[1] - 1e-9
    lo = linprog([0.0, 0.0, 1.0], a_ub, b_ub, bounds=[(s1, 1), (s2, 1), free]).x[2]
    hi = linprog([0.0, 0.0, -1.0], a_ub, b_ub, bounds=[(s1, 1), (s2, 1), free]).x[2]
    return r1.x[0], r2.x[1], min(max(t_com, lo), hi)


@settings(max_examples=60)
@given(moments, st.floats(0.0, 120.0))
def test_desaturation_matches_a_lexicographic_linear_program(m_com, t_com):
    rp = per_motor(m_com[0], m_com[1], 0.0, 0.0)
    yaw = per_motor(0.0, 0.0, m_com[2], 0.0)
    wt = t_com / (4.0 * VEHICLE.kt)
    s_rp, s_yaw, t = lexicographic_oracle(rp, yaw, wt)
    got = achieved(MotorAllocation(VEHICLE).allocate(m_com, t_com, (0.0, 0.0, 0.0), [0.0] * 4))
    want = [s_rp * m_com[0], s_rp * m_com[1], s_yaw * m_com[2], t * 4.0 * VEHICLE.kt]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * max(1.0, max(abs(x) for x in want)))


def test_full_thrust_keeps_roll_pitch_authority():
    """Thrust asked beyond the motors' limit: the thrust gives way so that roll and yaw are still delivered."""
    alloc = MotorAllocation(VEHICLE)
    m_com = (0.8, -0.3, 0.05)
    got = achieved(alloc.allocate(m_com, 200.0, (0.0, 0.0, 0.0), [0.0] * 4))
    close(got[:3], m_com, 1e-9)
    assert got[3] < 4.0 * VEHICLE.kt * W_MAX
    assert alloc.cut == [False, False, True]


def test_cut_counters_count_each_level():
    alloc = MotorAllocation(VEHICLE)
    alloc.allocate((0.0, 0.0, 0.0), 20.0, (0.0, 0.0, 0.0), [0.0] * 4)  # fits
    alloc.allocate((20.0, 0.0, 0.0), 50.0, (0.0, 0.0, 0.0), [0.0] * 4)  # roll cannot fit
    assert alloc.cut == [True, False, True]  # a scaled roll moment spans all motors: one thrust is left
    alloc.allocate((0.0, 0.0, 3.0), 50.0, (0.0, 0.0, 0.0), [0.0] * 4)  # yaw cannot fit
    assert alloc.cut == [False, True, True]
    alloc.allocate((0.0, 0.0, 0.0), 150.0, (0.0, 0.0, 0.0), [0.0] * 4)  # thrust cannot fit
    assert alloc.cut_counts == [1, 1, 3] and alloc.saturated_count == 3
    assert alloc.cut == [False, False, True]


def test_thrust_above_the_limit_is_clipped_and_counted():
    alloc = MotorAllocation(VEHICLE)
    out = alloc.allocate((0.0, 0.0, 0.0), 1e3, (0.0, 0.0, 0.0), [0.0] * 4)
    assert out == [VEHICLE.omega_max_rad_s] * 4
    assert alloc.saturated and alloc.saturated_count == 1
    alloc.allocate((0.0, 0.0, 0.0), 20.0, (0.0, 0.0, 0.0), [0.0] * 4)
    assert not alloc.saturated and alloc.saturated_count == 1
    alloc.reset()
    assert alloc.saturated_count == 0
