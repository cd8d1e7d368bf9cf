"""The two-link arm of eq. (67): M(q) q̈ + C(q, q̇) q̇ + T(q_d) + G(q) = u − Jᵀ(q) p(t).

Each term is a compiled function (``core.jit.njit``) named after the paper's
symbol, in scalar ``math`` arithmetic (it runs four times per RK4 step),
returning its entries as a tuple.  The arm enters as ``arm``, the float64
array of constant groups ``ArmParameters.constants`` (indices below), built
once.  Rows and signs follow docs/MODEL.md (readings 2–5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from delayed_arm_sim.core.jit import njit

#: Indices of ``ArmParameters.constants``: the constant groups of eqs. (68)-(71).
M11, M12, H, G1, G2, L_A, L_B = range(7)
ARM_SIZE = 7


@dataclass(frozen=True)
class ArmParameters:
    """m_a, m_b, L_a, L_b, L_ca, L_cb, I_a, I_b, g (section 4 of the paper)."""

    m_a: float = 1.0
    m_b: float = 0.7
    L_a: float = 0.36
    L_b: float = 0.32
    L_ca: float = 0.18
    L_cb: float = 0.16
    I_a: float = 56.12e-3
    I_b: float = 19.78e-3
    g: float = 9.81

    @classmethod
    def from_config(cls, config) -> "ArmParameters":
        """From the plant's ``params.Config``."""
        (m_a, m_b), (L_a, L_b) = config.link_mass, config.link_length
        (L_ca, L_cb), (I_a, I_b) = config.link_com, config.link_inertia
        return cls(m_a, m_b, L_a, L_b, L_ca, L_cb, I_a, I_b, config.gravity)

    @property
    def constants(self) -> np.ndarray:
        """The constant groups of eqs. (68)-(71) as the compiled functions take them:
        [m_b(L_a² + L_cb²) + m_a L_ca² + I_a + I_b, m_b L_cb² + I_b, m_b L_a L_cb,
        (m_a L_ca + m_b L_a) g, m_b L_cb g, L_a, L_b]."""
        mb, La, Lcb = self.m_b, self.L_a, self.L_cb
        c = np.empty(ARM_SIZE)
        c[M11] = mb * (La * La + Lcb * Lcb) + self.m_a * self.L_ca ** 2 + self.I_a + self.I_b
        c[M12] = mb * Lcb * Lcb + self.I_b
        c[H] = mb * La * Lcb                 # h / sin q2, and the cos q2 coefficient
        c[G1] = (self.m_a * self.L_ca + mb * La) * self.g
        c[G2] = mb * Lcb * self.g
        c[L_A] = self.L_a
        c[L_B] = self.L_b
        return c


@njit
def inertia_matrix(arm, q2):
    """M(q) = [[M11, M12], [M12, M22]], eq. (69): (M11, M12, M22)."""
    hc = arm[H] * math.cos(q2)
    return arm[M11] + 2.0 * hc, arm[M12] + hc, arm[M12]


@njit
def coriolis_matrix(arm, q2, qd1, qd2):
    """C(q, q̇) = [[−h q̇2, −h (q̇1 + q̇2)], [h q̇1, 0]], h = m_b L_a L_cb sin q2, eq. (70)."""
    h = arm[H] * math.sin(q2)
    return -h * qd2, -h * (qd1 + qd2), h * qd1, 0.0


@njit
def gravity_vector(arm, q1, q2):
    """G(q), eq. (68) with m_a L_ca (reading 2): (G1, G2)."""
    g12 = arm[G2] * math.cos(q1 + q2)
    return arm[G1] * math.cos(q1) + g12, g12


@njit
def jacobian(arm, q1, q2):
    """J(q), the end-point Jacobian, eq. (71) with reading 4: (J11, J12, J21, J22)."""
    s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
    La, Lb = arm[L_A], arm[L_B]
    return (-La * math.sin(q1) - Lb * s12, -Lb * s12,
            La * math.cos(q1) + Lb * c12, Lb * c12)


@njit
def delay_term(qd1, qd2):
    """T(q_d), eq. (72), of the delayed positions q_d1 = q1(t−ϑ1), q_d2 = q2(t−ϑ2)."""
    return (math.sin(qd1) * qd2 + math.exp(qd1 + qd2),
            math.cos(qd1 + qd2) + qd1 * qd2)


@njit
def forward_dynamics(arm, q1, q2, qd1, qd2, u1, u2, T1, T2, p1, p2):
    """q̈ = M⁻¹ (u − C q̇ − G − Jᵀ p − T), eq. (67) solved for q̈."""
    m11, m12, m22 = inertia_matrix(arm, q2)
    c11, c12, c21, _ = coriolis_matrix(arm, q2, qd1, qd2)
    g1, g2 = gravity_vector(arm, q1, q2)
    j11, j12, j21, j22 = jacobian(arm, q1, q2)
    # right-hand side; Jᵀ p = [J11 p1 + J21 p2, J12 p1 + J22 p2]
    b1 = u1 - (c11 * qd1 + c12 * qd2) - g1 - (j11 * p1 + j21 * p2) - T1
    b2 = u2 - c21 * qd1 - g2 - (j12 * p1 + j22 * p2) - T2
    det = m11 * m22 - m12 * m12
    return (m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det
