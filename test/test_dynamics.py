"""M, C, G, J, T and the forward dynamics of eq. (67), against docs/MODEL.md by hand.

Every expected number is worked out from the paper's parameters
(m_a = 1, m_b = 0.7, L_a = 0.36, L_b = 0.32, L_ca = 0.18, L_cb = 0.16,
I_a = 0.05612, I_b = 0.01978, g = 9.81) with the arithmetic written out, at
states chosen so the trigonometry is exact (cos 0 = 1, cos π/2 = 0,
sin π/2 = 1, sin π/6 = 1/2, cos π/3 = 1/2).  The properties (M symmetric
positive definite, Ṁ − 2C skew-symmetric, q̈ solving M q̈ = rhs) run over
random states with hypothesis.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delayed_arm_sim.core.arm_model import DelayedArmModel
from delayed_arm_sim.core.delay_line import VariableDelayLine
from delayed_arm_sim.core.dynamics import (
    ArmParameters,
    coriolis_matrix,
    delay_term,
    forward_dynamics,
    gravity_vector,
    inertia_matrix,
    jacobian,
)
from delayed_arm_sim.core.params import node_parameters, parameter_tree, CONFIGS
from dynamics_helpers import kinetic_energy, matrix_form

ARM = ArmParameters()          # the paper's values (section 4)
HALF_PI = math.pi / 2
approx = lambda x: pytest.approx(x, rel=1e-12, abs=1e-14)   # noqa: E731


def test_paper_parameters_are_the_defaults():
    """ArmParameters() and the plant's default config both hold section 4's numbers."""
    assert (ARM.m_a, ARM.m_b, ARM.L_a, ARM.L_b) == (1.0, 0.7, 0.36, 0.32)
    assert (ARM.L_ca, ARM.L_cb) == (0.36 / 2, 0.32 / 2)
    assert (ARM.I_a, ARM.I_b, ARM.g) == (56.12e-3, 19.78e-3, 9.81)
    cfg = CONFIGS["plant"](node_parameters(parameter_tree(), "plant"))
    assert ArmParameters.from_config(cfg) == ARM


# ------------------------------------------------------------------ M(q), eq. (69)


def test_inertia_at_q2_zero():
    # cos q2 = 1:
    # M11 = 0.7 (0.36² + 0.16² + 2·0.36·0.16) + 1·0.18² + 0.05612 + 0.01978
    #     = 0.7 (0.1296 + 0.0256 + 0.1152) + 0.0324 + 0.0759
    #     = 0.7 · 0.2704 + 0.1083 = 0.18928 + 0.1083 = 0.29758
    # M12 = 0.7 (0.16² + 0.36·0.16) + 0.01978 = 0.7 · 0.0832 + 0.01978 = 0.07802
    # M22 = 0.7 · 0.16² + 0.01978 = 0.01792 + 0.01978 = 0.0377
    assert inertia_matrix(ARM.constants, 0.0) == (approx(0.29758), approx(0.07802), approx(0.0377))


def test_inertia_at_q2_half_pi():
    # cos q2 = 0:
    # M11 = 0.7 (0.1296 + 0.0256) + 0.0324 + 0.0759 = 0.10864 + 0.1083 = 0.21694
    # M12 = 0.7 · 0.0256 + 0.01978 = 0.0377 = M22
    m11, m12, m22 = inertia_matrix(ARM.constants, HALF_PI)
    assert (m11, m12, m22) == (approx(0.21694), approx(0.0377), approx(0.0377))


def test_inertia_at_q2_third_pi():
    # cos q2 = 1/2:
    # M11 = 0.7 (0.1296 + 0.0256 + 0.1152 · 0.5) + 0.1083 = 0.7 · 0.2128 + 0.1083 = 0.25726
    # M12 = 0.7 (0.0256 + 0.0576 · 0.5) + 0.01978 = 0.7 · 0.0544 + 0.01978 = 0.05786
    M, _, _, _ = matrix_form(ARM, (1.234, math.pi / 3), (0.0, 0.0))  # M does not depend on q1
    np.testing.assert_allclose(M, [[0.25726, 0.05786], [0.05786, 0.0377]], rtol=1e-12)


# ------------------------------------------------------------------ C(q, q̇), eq. (70)


def test_coriolis_at_q2_half_pi():
    # h = m_b L_a L_cb sin q2 = 0.7 · 0.36 · 0.16 · 1 = 0.04032;  q̇ = (2, −3):
    # C11 = −h q̇2 = −0.04032 · (−3) = 0.12096
    # C12 = −h (q̇1 + q̇2) = −0.04032 · (−1) = 0.04032
    # C21 = h q̇1 = 0.04032 · 2 = 0.08064     (docs/MODEL.md reading 3; the paper's
    #       m_b L_a L_cb q̇2 sin q̇2 would give 0.04032 · (−3) sin(−3) = 0.01707...)
    # C22 = 0
    assert coriolis_matrix(ARM.constants, HALF_PI, 2.0, -3.0) == (
        approx(0.12096), approx(0.04032), approx(0.08064), 0.0)


def test_coriolis_at_q2_third_pi_and_zero():
    # h = 0.04032 · sin(π/3) = 0.04032 · 0.8660254037844386 = 0.034918144280588565
    # q̇ = (0.5, 1.5): C11 = −1.5 h, C12 = −2 h, C21 = 0.5 h
    h = 0.034918144280588565
    assert coriolis_matrix(ARM.constants, math.pi / 3, 0.5, 1.5) == (
        approx(-1.5 * h), approx(-2.0 * h), approx(0.5 * h), 0.0)
    # sin 0 = 0: no Coriolis or centrifugal torque at all
    assert coriolis_matrix(ARM.constants, 0.0, 3.0, -7.0) == (0.0, 0.0, 0.0, 0.0)


# ------------------------------------------------------------------ G(q), eq. (68)


def test_gravity_at_zero():
    # G1 = (m_a L_ca + m_b L_a) g cos q1 + m_b L_cb g cos(q1 + q2)
    #    = (0.18 + 0.252) · 9.81 + 0.112 · 9.81 = 4.23792 + 1.09872 = 5.33664
    # G2 = 0.112 · 9.81 = 1.09872
    assert gravity_vector(ARM.constants, 0.0, 0.0) == (approx(5.33664), approx(1.09872))


def test_gravity_uses_m_a_L_ca():
    # q = (0, π/2): cos(q1 + q2) = 0, so G1 = (1 · 0.18 + 0.7 · 0.36) · 9.81 = 0.432 · 9.81
    # = 4.23792 (docs/MODEL.md reading 2; the paper's m_a L_cb would give 0.412 · 9.81 = 4.04172)
    g1, g2 = gravity_vector(ARM.constants, 0.0, HALF_PI)
    assert g1 == approx(4.23792)
    assert g2 == pytest.approx(0.0, abs=1e-15)


def test_gravity_at_half_pi_half_pi():
    # q = (π/2, π/2): cos q1 = 0, cos(q1 + q2) = cos π = −1: G1 = G2 = −1.09872
    g1, g2 = gravity_vector(ARM.constants, HALF_PI, HALF_PI)
    assert (g1, g2) == (approx(-1.09872), approx(-1.09872))


# ------------------------------------------------------------------ J(q), eq. (71)


def test_jacobian_at_zero():
    # J11 = −0.36 · 0 − 0.32 · 0 = 0,  J12 = 0,  J21 = 0.36 + 0.32 = 0.68,  J22 = 0.32
    assert jacobian(ARM.constants, 0.0, 0.0) == (0.0, 0.0, approx(0.68), approx(0.32))


def test_jacobian_J11_sign():
    # q = (π/2, 0): J11 = −0.36 · 1 − 0.32 · 1 = −0.68 (docs/MODEL.md reading 4; the
    # paper's −L_a sin q1 + L_b sin(q1+q2) would give −0.04), J12 = −0.32,
    # J21 = 0.36 cos(π/2) + 0.32 cos(π/2) = 0, J22 = 0
    j11, j12, j21, j22 = jacobian(ARM.constants, HALF_PI, 0.0)
    assert (j11, j12) == (approx(-0.68), approx(-0.32))
    assert (j21, j22) == (pytest.approx(0.0, abs=1e-15), pytest.approx(0.0, abs=1e-15))


def test_jacobian_at_sixth_pi_third_pi():
    # q = (π/6, π/3), q1 + q2 = π/2: sin q1 = 1/2, cos q1 = √3/2:
    # J11 = −0.36 · 0.5 − 0.32 · 1 = −0.5,   J12 = −0.32
    # J21 = 0.36 · √3/2 + 0.32 · 0 = 0.18 √3 = 0.31176914536239786,   J22 = 0
    j11, j12, j21, j22 = jacobian(ARM.constants, math.pi / 6, math.pi / 3)
    assert (j11, j12, j21) == (approx(-0.5), approx(-0.32), approx(0.31176914536239786))
    assert j22 == pytest.approx(0.0, abs=1e-15)


@settings(max_examples=50, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi))
def test_jacobian_is_the_derivative_of_the_end_point(q1, q2):
    """J = ∂(x, y)/∂(q1, q2) of x = L_a cos q1 + L_b cos(q1+q2), y = L_a sin q1 + L_b sin(q1+q2)."""
    def end_point(a, b):
        return np.array([0.36 * math.cos(a) + 0.32 * math.cos(a + b),
                         0.36 * math.sin(a) + 0.32 * math.sin(a + b)])
    eps = 1e-6
    d1 = (end_point(q1 + eps, q2) - end_point(q1 - eps, q2)) / (2 * eps)
    d2 = (end_point(q1, q2 + eps) - end_point(q1, q2 - eps)) / (2 * eps)
    numeric = np.column_stack([d1, d2])
    np.testing.assert_allclose(np.array(jacobian(ARM.constants, q1, q2)).reshape(2, 2), numeric,
                               atol=1e-9)


# ------------------------------------------------------------------ T(q_d), eq. (72)


def test_delay_term_by_hand():
    # q_d = (0, 0):  T1 = sin 0 · 0 + e⁰ = 1,  T2 = cos 0 + 0 · 0 = 1
    assert delay_term(0.0, 0.0) == (1.0, 1.0)
    # q_d = (π/2, −π/2):  T1 = 1 · (−π/2) + e⁰ = 1 − 1.5707963267948966 = −0.5707963267948966
    #                     T2 = cos 0 + (π/2)(−π/2) = 1 − 2.4674011002723395 = −1.4674011002723395
    assert delay_term(HALF_PI, -HALF_PI) == (approx(-0.5707963267948966),
                                              approx(-1.4674011002723395))
    # q_d = (0.5, 1):  T1 = sin 0.5 + e^1.5 = 0.479425538604203 + 4.4816890703380645
    #                  T2 = cos 1.5 + 0.5 = 0.0707372016677029 + 0.5
    assert delay_term(0.5, 1.0) == (approx(0.479425538604203 + 4.4816890703380645),
                                    approx(0.5707372016677029))


# ------------------------------------------------------------------ eq. (67)


def test_forward_dynamics_with_gravity_cancelled_is_at_rest():
    # q = q̇ = 0, u = G(0) = (5.33664, 1.09872), no T, no p: q̈ = 0
    qdd = forward_dynamics(ARM.constants, 0.0, 0.0, 0.0, 0.0, 5.33664, 1.09872, 0.0, 0.0, 0.0, 0.0)
    assert qdd == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.0, abs=1e-12))


def test_paper_scenario_acceleration_at_t0():
    """The paper's plant at t = 0, q = q̇ = 0, u = 0: every term of eq. (67) at once.

    ϑ(0) = (1.5 sin 0, 0.7 cos 0) = (0, 0.7): q_d1 = q1(0) = 0, q_d2 = q2(−0.7) = q2(0) = 0,
    so T = (1, 1).  p(0) = (0.5 sin 0 + 1.5, 1.5 cos 0 + 0.5) = (1.5, 2.0);
    Jᵀ p = (J11 p1 + J21 p2, J12 p1 + J22 p2) = (0.68 · 2, 0.32 · 2) = (1.36, 0.64).
    rhs = −G − Jᵀp − T = (−5.33664 − 1.36 − 1, −1.09872 − 0.64 − 1) = (−7.69664, −2.73872).
    det M = 0.29758 · 0.0377 − 0.07802² = 0.011218766 − 0.0060871204 = 0.0051316456.
    q̈1 = (0.0377 · (−7.69664) − 0.07802 · (−2.73872)) / det
    q̈2 = (0.29758 · (−2.73872) − 0.07802 · (−7.69664)) / det
    """
    cfg = CONFIGS["plant"](node_parameters(parameter_tree(), "plant"))
    model = DelayedArmModel.from_config(cfg)
    history = VariableDelayLine(2e-4, 1.5, (0.0, 0.0))
    assert model.delays.value(0.0) == (0.0, pytest.approx(0.7, rel=1e-15))
    assert model.disturbance.value(0.0) == (1.5, pytest.approx(2.0, rel=1e-15))
    det = 0.0051316456
    qdd1 = (0.0377 * -7.69664 - 0.07802 * -2.73872) / det
    qdd2 = (0.29758 * -2.73872 - 0.07802 * -7.69664) / det
    d = model.derivatives(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, history)
    assert d[:2] == (0.0, 0.0)
    assert d[2:] == (approx(qdd1), approx(qdd2))


def test_kinetic_energy_by_hand():
    # q2 = 0, q̇ = (1, −2):  ½ (0.29758 · 1 + 2 · 0.07802 · (−2) + 0.0377 · 4)
    #                     = ½ (0.29758 − 0.31208 + 0.1508) = ½ · 0.1363 = 0.06815
    assert kinetic_energy(ARM, (0.0, 0.0), (1.0, -2.0)) == approx(0.06815)


# ------------------------------------------------------------------ properties

angles = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)
speeds = st.floats(-20.0, 20.0, allow_nan=False)
positive = st.floats(0.01, 5.0)


@st.composite
def arms(draw):
    """Physically valid arms: positive masses, lengths, inertias, centres of mass on the links."""
    L_a, L_b = draw(positive), draw(positive)
    return ArmParameters(draw(positive), draw(positive), L_a, L_b,
                         draw(st.floats(0.05, 1.0)) * L_a, draw(st.floats(0.05, 1.0)) * L_b,
                         draw(st.floats(1e-3, 1.0)), draw(st.floats(1e-3, 1.0)), 9.81)


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.just(ARM), arms()), angles, angles)
def test_inertia_symmetric_positive_definite(arm, q1, q2):
    M, _, _, _ = matrix_form(arm, (q1, q2), (0.0, 0.0))
    assert M[0, 1] == M[1, 0]
    eig = np.linalg.eigvalsh(M)
    assert eig.min() > 0
    # leading minors (Sylvester): M11 > 0 and det M > 0
    assert M[0, 0] > 0 and M[0, 0] * M[1, 1] - M[0, 1] ** 2 > 0


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.just(ARM), arms()), angles, angles, speeds, speeds)
def test_mdot_minus_2c_skew_symmetric(arm, q1, q2, v1, v2):
    """Notation 1: Ṁ − 2C is skew-symmetric; Ṁ ≈ (M(q + ε q̇) − M(q − ε q̇)) / 2ε."""
    eps = 1e-6
    Mp, _, _, _ = matrix_form(arm, (q1 + eps * v1, q2 + eps * v2), (0.0, 0.0))
    Mm, _, _, _ = matrix_form(arm, (q1 - eps * v1, q2 - eps * v2), (0.0, 0.0))
    Mdot = (Mp - Mm) / (2 * eps)
    _, C, _, _ = matrix_form(arm, (q1, q2), (v1, v2))
    N = Mdot - 2 * C
    # the central difference errs by O(ε² |q̇|³ m_b L_a L_cb) and rounds at ~1e-16 |M| / ε,
    # plus the rounding of its arguments q ± ε q̇, ~1e-16 |q| / ε times |∂M/∂q| ≲ |M|
    tol = (1e-9 * np.abs(Mp).max() * (1.0 + abs(q1) + abs(q2))
           + 1e-12 * arm.m_b * arm.L_a * arm.L_cb * (abs(v1) + abs(v2) + 1.0) ** 3)
    assert np.abs(N + N.T).max() <= tol
    # its diagonal vanishes (Ṁ11 = −2 h q̇2 = 2 C11, Ṁ22 = 0 = 2 C22), while the
    # off-diagonal N12 = −N21 = h (2 q̇1 + q̇2) does not in general
    assert abs(N[0, 0]) <= tol and abs(N[1, 1]) <= tol


@settings(max_examples=200, deadline=None)
@given(angles, angles, speeds, speeds,
       st.floats(-50, 50), st.floats(-50, 50), st.floats(-5, 5), st.floats(-5, 5),
       st.floats(-3, 3), st.floats(-3, 3))
def test_forward_dynamics_solves_eq67(q1, q2, v1, v2, u1, u2, T1, T2, p1, p2):
    """M q̈ = u − C q̇ − G − Jᵀ p − T, multiplied back with the (hand-checked) matrices."""
    qdd = np.array(forward_dynamics(ARM.constants, q1, q2, v1, v2, u1, u2, T1, T2, p1, p2))
    M, C, G, J = matrix_form(ARM, (q1, q2), (v1, v2))
    rhs = np.array([u1, u2]) - C @ np.array([v1, v2]) - G - J.T @ np.array([p1, p2]) \
        - np.array([T1, T2])
    np.testing.assert_allclose(M @ qdd, rhs, rtol=1e-9, atol=1e-9 * (1 + np.abs(rhs).max()))
