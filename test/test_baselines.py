"""The baseline laws (issue 11) against hand-derived torques, and their parameters."""

from __future__ import annotations

import math

import pytest

from delayed_arm_sim.core.law_interface import Controller as BaselineController
from delayed_arm_sim.core.params import ParameterError, experiment_configs, parameter_tree

G = 9.81
# the paper's arm: G1 = (m_a L_ca + m_b L_a) g cos q1 + m_b L_cb g cos(q1 + q2)
G1_0 = (1.0 * 0.18 + 0.7 * 0.36) * G + 0.7 * 0.16 * G
G2_0 = 0.7 * 0.16 * G


def controller(**params):
    tree = parameter_tree({"controller": {"ros__parameters": params}})
    return experiment_configs(tree)[2]


def test_pd_gravity_by_hand():
    law = BaselineController(controller(law="pd_gravity",
                                        pd_gravity={"kp": [100.0, 50.0], "kd": [10.0, 5.0]}))
    # q = 0, q̇ = (1, −2), y_r = (0.1, −0.2), ẏ_r = 0: u = −K_p z1 − K_d ż1 + G(0)
    u, diagnostics = law.step(0.0, (0.0, 0.0), (1.0, -2.0), (0.1, -0.2), (0.0, 0.0))
    assert u[0] == pytest.approx(100.0 * 0.1 - 10.0 * 1.0 + G1_0, rel=1e-14)
    assert u[1] == pytest.approx(-50.0 * 0.2 + 5.0 * 2.0 + G2_0, rel=1e-14)
    assert diagnostics == pytest.approx((-0.1, 0.2))   # z1


def test_computed_torque_on_the_reference_is_the_inverse_dynamics():
    law = BaselineController(controller(law="computed_torque"))
    q, qdot, ydd = (0.3, -0.5), (0.7, 0.2), (1.5, -0.4)
    u, _ = law.step(0.0, q, qdot, q, qdot, True, ydd)
    # z1 = ż1 = 0: u = M(q) ÿ_r + C(q, q̇) q̇ + G(q), M, C, G of eqs. (68)-(70) by hand
    ma, mb, La, Lca, Lcb, Ia, Ib = 1.0, 0.7, 0.36, 0.18, 0.16, 0.05612, 0.01978
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    m11 = ma * Lca ** 2 + mb * (La ** 2 + Lcb ** 2 + 2 * La * Lcb * c2) + Ia + Ib
    m12 = mb * (Lcb ** 2 + La * Lcb * c2) + Ib
    m22 = mb * Lcb ** 2 + Ib
    h = mb * La * Lcb * s2
    g1 = (ma * Lca + mb * La) * G * math.cos(q[0]) + mb * Lcb * G * math.cos(q[0] + q[1])
    g2 = mb * Lcb * G * math.cos(q[0] + q[1])
    u1 = m11 * ydd[0] + m12 * ydd[1] - h * qdot[1] * qdot[0] - h * (qdot[0] + qdot[1]) * qdot[1] + g1
    u2 = m12 * ydd[0] + m22 * ydd[1] + h * qdot[0] * qdot[0] + g2
    assert u == pytest.approx((u1, u2), rel=1e-12)


def test_nominal_model_follows_the_plant_unless_set():
    tree = parameter_tree({"plant": {"ros__parameters": {"link_mass": [2.0, 1.0]}}})
    assert experiment_configs(tree)[2].nominal[:2] == (2.0, 1.0)
    tree = parameter_tree({"plant": {"ros__parameters": {"link_mass": [2.0, 1.0]}},
                           "controller": {"ros__parameters": {
                               "nominal": {"link_mass": [1.5, 0.5]}}}})
    nominal = experiment_configs(tree)[2].nominal
    assert nominal[:2] == (1.5, 0.5) and nominal[2:4] == (0.36, 0.32)


def test_a_wrong_nominal_is_off_by_its_error():
    """PD-gravity at rest on the reference: u = Ĝ(q), so a nominal g off by 10 %
    gives 10 % less torque."""
    exact = BaselineController(controller(law="pd_gravity"))
    off = BaselineController(controller(law="pd_gravity", nominal={"gravity": 0.9 * G}))
    args = (0.0, (0.2, 0.1), (0.0, 0.0), (0.2, 0.1), (0.0, 0.0))
    assert off.step(*args)[0] == pytest.approx(tuple(0.9 * u for u in exact.step(*args)[0]))


def test_law_selection_and_refusals():
    assert BaselineController(controller()).law.name == "adaptive_nn"
    assert BaselineController(controller(law="computed_torque")).law.labels == (
        "z1.joint1", "z1.joint2")
    with pytest.raises(ParameterError, match=r"^controller\.law: no law 'lqr': neither an "
                                             r"entry point of delayed_arm_sim\.laws \(adaptive_nn"):
        controller(law="lqr")
    with pytest.raises(ParameterError, match=r"^controller\.pd_gravity\.kp: must be a list"):
        controller(pd_gravity={"kp": [1.0]})
    with pytest.raises(ParameterError, match=r"^controller\.nominal\.link_mass: must be"):
        controller(nominal={"link_mass": [0.0, 1.0]})
