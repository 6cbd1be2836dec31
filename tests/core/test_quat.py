"""fcstack.quat against rotation.json / kinematics.json (eqs. 3, 6, 19, 64-67) and against scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fcstack.core.quat import (
    attitude_error_xi,
    euler_from_quat,
    kinematics,
    qconj,
    qdot,
    qmul,
    qnormalize,
    quat_from_euler,
    quat_from_matrix,
    rates_from_quat_derivative,
    rotate,
    rotation_matrix,
    same_hemisphere,
)

TOL = 1e-12


def close(got, want, tol=TOL, what=""):
    np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=tol, atol=tol, err_msg=what)


def to_scipy(q):
    """scipy's Rotation is scalar LAST."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def from_scipy(r: Rotation):
    x, y, z, w = r.as_quat()
    return (w, x, y, z)


def equal_up_to_sign(got, want, tol=TOL, what=""):
    sign = 1.0 if np.dot(got, want) >= 0.0 else -1.0
    close(sign * np.asarray(got), want, tol, what)


unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def quaternions(draw):
    v = [draw(unit) for _ in range(4)]
    n = math.sqrt(sum(x * x for x in v))
    if n < 1e-3:
        v, n = [1.0, 0.0, 0.0, 0.0], 1.0
    return tuple(x / n for x in v)


@st.composite
def vec3(draw, bound=10.0):
    return tuple(draw(st.floats(-bound, bound, allow_nan=False)) for _ in range(3))


# --- rotation.json ---------------------------------------------------------------------------------------


def test_vector_file_has_the_cases_described(vectors):
    assert len(vectors("rotation")["cases"]) == 30
    assert len(vectors("kinematics")["cases"]) == 20


def test_rotation_matrix_eq3(vectors):
    for i, c in enumerate(vectors("rotation")["cases"]):
        close(rotation_matrix(tuple(c["q"])), c["R"], what=f"case {i} {c['label']}")
        close(rotation_matrix(tuple(c["q_com"])), c["R_com"], what=f"case {i} R_com")


def test_quat_from_matrix_shepperd_sign_convention(vectors):
    for i, c in enumerate(vectors("rotation")["cases"]):
        m = tuple(tuple(row) for row in c["R"])
        q = quat_from_matrix(m)
        close(q, c["q_from_R"], what=f"case {i} {c['label']}")
        assert q[0] >= 0.0


def test_quat_from_euler_eq66_corrected_d_row(vectors):
    for i, c in enumerate(vectors("rotation")["cases"]):
        q = quat_from_euler(*c["euler"])
        close(q, c["q_euler"], what=f"case {i} euler {c['euler']}")
        close(rotation_matrix(q), c["R_euler"], what=f"case {i} R_euler")


def test_attitude_error_xi_eq67(vectors):
    for i, c in enumerate(vectors("rotation")["cases"]):
        close(attitude_error_xi(tuple(c["q"]), tuple(c["q_com"])), c["xi"], what=f"case {i} {c['xi_pair_label']}")


def test_xi_double_cover_and_exact_half_turn(vectors):
    cases = vectors("rotation")["cases"]
    q = tuple(cases[1]["q"])
    assert attitude_error_xi(q, tuple(-x for x in q)) == 0.0
    assert attitude_error_xi(tuple(cases[3]["q"]), tuple(cases[3]["q_com"])) == 2.0
    assert attitude_error_xi((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)) == 2.0


@given(quaternions(), quaternions())
def test_xi_equals_two_minus_two_abs_cos_half_angle(q, q_com):
    angle = (to_scipy(q_com).inv() * to_scipy(q)).magnitude()
    xi = attitude_error_xi(q, q_com)
    assert 0.0 <= xi <= 2.0
    # |cos(angle / 2)| = |q . q_com|. Next to 180 deg, xi from the vector part is ill-conditioned: a norm
    # off by one ulp moves it by up to sqrt(eps) (the vector file notes the same for eq. 67 itself)
    c = abs(qdot(q, q_com))
    close(xi, 2.0 - 2.0 * c, 1e-12 + min(4e-8, 1e-15 / max(c * c, 1e-300)))
    if angle < 3.0:  # scipy's angle itself is ill-conditioned next to 180 deg
        close(xi, 2.0 - 2.0 * abs(math.cos(0.5 * angle)), 1e-9)
    # sign of either quaternion is irrelevant
    assert attitude_error_xi(tuple(-x for x in q), q_com) == pytest.approx(xi, abs=1e-15)
    # eq. 67 as printed, through the matrices
    r, rc = np.array(rotation_matrix(q)), np.array(rotation_matrix(q_com))
    close(xi, 2.0 - math.sqrt(max(0.0, 1.0 + np.sum(rc * r))), 1e-7)


def test_xi_small_error_has_no_cancellation():
    e = 1e-9  # rotation angle: xi = 2 - 2 cos(e / 2) ~ e^2 / 4, far below round-off of 2 - 2 cos
    q = (math.cos(e / 2), math.sin(e / 2), 0.0, 0.0)
    close(attitude_error_xi(q, (1.0, 0.0, 0.0, 0.0)), e * e / 4, 1e-6 * e * e)


# --- against scipy -----------------------------------------------------------------------------------------


@given(quaternions())
def test_rotation_matrix_matches_scipy(q):
    close(rotation_matrix(q), to_scipy(q).as_matrix())


@given(quaternions(), vec3())
def test_rotate_is_r_times_v_body_to_ned(q, v):
    close(rotate(q, v), to_scipy(q).apply(v), 1e-12)
    close(rotate(q, v), np.array(rotation_matrix(q)) @ np.array(v), 1e-12)


@given(quaternions())
def test_quat_from_matrix_roundtrip_and_scipy(q):
    m = rotation_matrix(q)
    got = quat_from_matrix(m)
    assert got[0] >= 0.0
    equal_up_to_sign(got, q, 1e-12)
    equal_up_to_sign(got, from_scipy(Rotation.from_matrix(np.array(m))), 1e-12)


@pytest.mark.parametrize("a", [1e-9, -1e-9, 1e-3, -1e-3, 0.0])
@pytest.mark.parametrize("axis", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.3, -0.8, 0.52)])
def test_quat_from_matrix_near_half_turn(a, axis):
    n = math.sqrt(sum(x * x for x in axis))
    s = math.sqrt(1.0 - a * a)
    q = (a, s * axis[0] / n, s * axis[1] / n, s * axis[2] / n)
    got = quat_from_matrix(rotation_matrix(q))
    equal_up_to_sign(got, q, 1e-12, f"a={a}")
    assert got[0] >= 0.0
    if a == 0.0:
        assert next(x for x in got[1:] if x != 0.0) > 0.0
    close(rotation_matrix(got), rotation_matrix(q), 1e-12)


@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi), st.sampled_from([math.pi / 2, -math.pi / 2]))
def test_euler_at_pitch_exactly_90_deg_matches_scipy(phi, psi, theta):
    q = quat_from_euler(phi, theta, psi)
    close(math.fsum(x * x for x in q), 1.0, 1e-15)
    # scipy's intrinsic "ZYX" is R = Rz(psi) Ry(theta) Rx(phi), the aircraft convention of eq. 66
    close(rotation_matrix(q), Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix(), 1e-12)


@given(st.floats(-math.pi, math.pi), st.floats(-1.4, 1.4), st.floats(-math.pi, math.pi))
def test_euler_matches_scipy_and_round_trips(phi, theta, psi):
    q = quat_from_euler(phi, theta, psi)
    close(rotation_matrix(q), Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix(), 1e-12)
    back = euler_from_quat(q)
    close(back[1], theta, 1e-12)
    # roll and yaw are angles: compare on the circle
    for got, want in ((back[0], phi), (back[2], psi)):
        assert abs(math.remainder(got - want, 2.0 * math.pi)) < 1e-11


def test_euler_from_quat_pitch_clamped_at_the_singularity():
    phi, theta, psi = euler_from_quat(quat_from_euler(0.0, math.pi / 2, 0.0))
    assert theta == pytest.approx(math.pi / 2, abs=1e-7)
    assert all(math.isfinite(x) for x in (phi, theta, psi))


# --- products, conjugates, hemispheres ---------------------------------------------------------------------


@given(quaternions(), quaternions(), quaternions())
def test_product_identities(p, q, r):
    close(qmul(qmul(p, q), r), qmul(p, qmul(q, r)), 1e-14)
    # R(p q) = R(p) R(q): the product composes body-to-NED rotations
    close(rotation_matrix(qmul(p, q)), np.array(rotation_matrix(p)) @ np.array(rotation_matrix(q)), 1e-13)
    close(qconj(qmul(p, q)), qmul(qconj(q), qconj(p)), 1e-15)
    close(qmul(q, qconj(q)), (1.0, 0.0, 0.0, 0.0), 1e-15)
    close(math.sqrt(qdot(qmul(p, q), qmul(p, q))), 1.0, 1e-14)
    equal_up_to_sign(qmul(p, q), from_scipy(to_scipy(p) * to_scipy(q)), 1e-13)


def test_qmul_hamilton_units():
    i, j, k = (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    assert qmul(i, j) == k
    assert qmul(j, k) == i
    assert qmul(k, i) == j
    assert qmul(i, i) == (-1.0, 0.0, 0.0, 0.0)
    assert qmul(qmul(i, j), k) == (-1.0, 0.0, 0.0, 0.0)


def test_qnormalize():
    close(qnormalize((2.0, 0.0, 0.0, 0.0)), (1.0, 0.0, 0.0, 0.0))
    close(qnormalize((1.0, 1.0, 1.0, 1.0)), (0.5, 0.5, 0.5, 0.5))


@given(quaternions(), quaternions())
def test_same_hemisphere(q, ref):
    got = same_hemisphere(q, ref)
    assert got == q or got == tuple(-x for x in q)
    assert qdot(got, ref) >= 0.0
    if qdot(q, ref) >= 0.0:
        assert got == q


# --- kinematics.json: eqs. 6 and 19 -----------------------------------------------------------------------


def test_kinematics_eq6(vectors):
    for i, c in enumerate(vectors("kinematics")["cases"]):
        close(kinematics(tuple(c["beta"]), tuple(c["omega"])), c["beta_dot"], 1e-13, f"case {i} {c['label']}")


def test_rates_from_quat_derivative_eq19(vectors):
    for i, c in enumerate(vectors("kinematics")["cases"]):
        beta = tuple(c["beta"])
        close(rates_from_quat_derivative(beta, tuple(c["beta_dot"])), c["omega_from_eq19"], 1e-13, f"case {i}")
        close(rates_from_quat_derivative(beta, tuple(c["beta_dot"])), c["omega"], 1e-13, f"case {i}")


def test_rates_from_general_non_tangent_derivative(vectors):
    """Eq. 19 applied literally to a beta_dot with a component along beta: the radial part is dropped."""
    for i, c in enumerate(vectors("kinematics")["cases"]):
        beta, bd = tuple(c["beta"]), tuple(c["beta_dot_general"])
        close(rates_from_quat_derivative(beta, bd), c["omega_eq19_general"], 1e-13, f"case {i}")
        close(2.0 * qdot(beta, bd), c["beta_dot_general_radial"], 1e-13, f"case {i}")
        # adding any multiple of beta does not change the rates
        shifted = tuple(bd[k] + 0.37 * beta[k] for k in range(4))
        close(rates_from_quat_derivative(beta, shifted), c["omega_eq19_general"], 1e-13, f"case {i}")


@given(quaternions(), vec3())
def test_kinematics_is_half_q_times_pure_omega(q, w):
    qd = kinematics(q, w)
    close(qd, [0.5 * x for x in qmul(q, (0.0, *w))], 1e-14)
    assert abs(qdot(q, qd)) < 1e-13  # tangent: keeps |q| = 1
    close(rates_from_quat_derivative(q, qd), w, 1e-13)
