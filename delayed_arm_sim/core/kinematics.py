"""Forward kinematics of the planar two-link arm: the elbow and the end point.

With q_i measured as in docs/MODEL.md (q1 from the base's x axis, q2 relative to
link 1) and L_a, L_b the link lengths (``plant.link_length``):

    elbow      p_1 = (L_a cos q1,  L_a sin q1)
    end point  p_2 = p_1 + (L_b cos(q1 + q2),  L_b sin(q1 + q2))

whose derivative with respect to q is the end-point Jacobian J of docs/MODEL.md
(reading 4: J11 = −L_a sin q1 − L_b sin(q1+q2); ``dynamics.jacobian``).  Scalar ``math`` only, no ROS, so the
function can be compiled as it is (numba ``njit``).
"""

from __future__ import annotations

import math


def forward_kinematics(q1: float, q2: float, L_a: float, L_b: float):
    """(x1, y1, x2, y2): the elbow p_1 and the end point p_2 in the base plane."""
    x1 = L_a * math.cos(q1)
    y1 = L_a * math.sin(q1)
    a = q1 + q2
    return x1, y1, x1 + L_b * math.cos(a), y1 + L_b * math.sin(a)

