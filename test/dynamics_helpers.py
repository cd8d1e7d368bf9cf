"""M, C, G, J as numpy arrays and the kinetic energy: the arm's terms as the
tests read them, from the compiled scalar functions of ``core.dynamics``."""

import numpy as np

from delayed_arm_sim.core.dynamics import (
    ArmParameters,
    coriolis_matrix,
    gravity_vector,
    inertia_matrix,
    jacobian,
)


def matrix_form(parameters: ArmParameters, q, qdot):
    """M, C, G, J at (q, q̇) as numpy arrays."""
    arm = parameters.constants
    m11, m12, m22 = inertia_matrix(arm, q[1])
    return (np.array([[m11, m12], [m12, m22]]),
            np.array(coriolis_matrix(arm, q[1], qdot[0], qdot[1])).reshape(2, 2),
            np.array(gravity_vector(arm, q[0], q[1])),
            np.array(jacobian(arm, q[0], q[1])).reshape(2, 2))


def kinetic_energy(parameters: ArmParameters, q, qdot) -> float:
    """½ q̇ᵀ M(q) q̇."""
    m11, m12, m22 = inertia_matrix(parameters.constants, q[1])
    return 0.5 * (m11 * qdot[0] ** 2 + 2 * m12 * qdot[0] * qdot[1] + m22 * qdot[1] ** 2)
