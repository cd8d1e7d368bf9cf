"""Forward kinematics against hand values and against docs/MODEL.md's Jacobian."""

import math

from hypothesis import given, strategies as st

from delayed_arm_sim.core.kinematics import forward_kinematics

L_A, L_B = 0.36, 0.32


def test_hand_values():
    # stretched along x, folded up, and the elbow straight up with link 2 back along −x
    assert forward_kinematics(0.0, 0.0, L_A, L_B) == (L_A, 0.0, L_A + L_B, 0.0)
    x1, y1, x2, y2 = forward_kinematics(math.pi / 2, 0.0, L_A, L_B)
    assert math.isclose(x1, 0.0, abs_tol=1e-15) and math.isclose(y1, L_A)
    assert math.isclose(x2, 0.0, abs_tol=1e-15) and math.isclose(y2, L_A + L_B)
    x1, y1, x2, y2 = forward_kinematics(math.pi / 2, math.pi / 2, L_A, L_B)
    assert math.isclose(x2, -L_B, abs_tol=1e-15) and math.isclose(y2, L_A)


angles = st.floats(-10, 10, allow_nan=False)


@given(angles, angles)
def test_link_lengths_kept(q1, q2):
    x1, y1, x2, y2 = forward_kinematics(q1, q2, L_A, L_B)
    assert math.isclose(math.hypot(x1, y1), L_A)
    assert math.isclose(math.hypot(x2 - x1, y2 - y1), L_B)


@given(angles, angles)
def test_derivative_is_models_jacobian(q1, q2):
    """∂p_2/∂q by central differences = J of docs/MODEL.md (reading 4), written out here."""
    J = ((-L_A * math.sin(q1) - L_B * math.sin(q1 + q2), -L_B * math.sin(q1 + q2)),
         (L_A * math.cos(q1) + L_B * math.cos(q1 + q2), L_B * math.cos(q1 + q2)))
    h = 1e-6
    for j, (d1, d2) in enumerate(((h, 0.0), (0.0, h))):
        plus = forward_kinematics(q1 + d1, q2 + d2, L_A, L_B)
        minus = forward_kinematics(q1 - d1, q2 - d2, L_A, L_B)
        for i, index in enumerate((2, 3)):
            assert math.isclose((plus[index] - minus[index]) / (2 * h), J[i][j], abs_tol=1e-8)
