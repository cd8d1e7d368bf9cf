"""Two baseline laws to compare the paper's with (issue 11; not in the paper).

Both use a nominal model M̂, Ĉ, Ĝ (``controller.nominal.*``, the plant's values
unless set off them) through the plant's own functions of eqs. (68)–(70)
(``core.dynamics``); neither knows the delayed term T(q_d) or the
disturbance Jᵀ p.  With z1 = q − y_r (eq. (5)) and ż1 = q̇ − ẏ_r:

- PD with gravity compensation: u = −K_p z1 − K_d ż1 + Ĝ(q);
- computed torque: u = M̂(q)(ÿ_r − K_d ż1 − K_p z1) + Ĉ(q, q̇) q̇ + Ĝ(q).

Both are static (no state), so a sample's command depends on that sample
alone.  ``step`` has the signature of ``AdaptiveNNController.step`` with ÿ_r
added; the diagnostics fill z1 and z1_tilde (= z1) of ``DIAGNOSTIC_LABELS``
and leave the adaptive law's other signals at zero (Y = 1).
"""

from __future__ import annotations

from delayed_arm_sim.core.dynamics import (
    ArmParameters,
    coriolis_matrix,
    gravity_vector,
    inertia_matrix,
)


def pd_gravity(kp, kd, nominal: ArmParameters, q, qdot, y_r, y_r_dot):
    """u = −K_p z1 − K_d ż1 + Ĝ(q)."""
    g1, g2 = gravity_vector(nominal, q[0], q[1])
    return (-kp[0] * (q[0] - y_r[0]) - kd[0] * (qdot[0] - y_r_dot[0]) + g1,
            -kp[1] * (q[1] - y_r[1]) - kd[1] * (qdot[1] - y_r_dot[1]) + g2)


def computed_torque(kp, kd, nominal: ArmParameters, q, qdot, y_r, y_r_dot, y_r_ddot):
    """u = M̂(q)(ÿ_r − K_d ż1 − K_p z1) + Ĉ(q, q̇) q̇ + Ĝ(q)."""
    a1 = y_r_ddot[0] - kd[0] * (qdot[0] - y_r_dot[0]) - kp[0] * (q[0] - y_r[0])
    a2 = y_r_ddot[1] - kd[1] * (qdot[1] - y_r_dot[1]) - kp[1] * (q[1] - y_r[1])
    m11, m12, m22 = inertia_matrix(nominal, q[1])
    c11, c12, c21, c22 = coriolis_matrix(nominal, q[1], qdot[0], qdot[1])
    g1, g2 = gravity_vector(nominal, q[0], q[1])
    return (m11 * a1 + m12 * a2 + c11 * qdot[0] + c12 * qdot[1] + g1,
            m12 * a1 + m22 * a2 + c21 * qdot[0] + c22 * qdot[1] + g2)


class BaselineController:
    """``controller.law`` pd_gravity or computed_torque, with ``step`` like the
    adaptive law's."""

    def __init__(self, config):
        c = config
        self.config = c
        self.law = c.law
        self.nominal = ArmParameters(*c.nominal)
        if c.law == "pd_gravity":
            self.kp, self.kd = c.pd_kp, c.pd_kd
        elif c.law == "computed_torque":
            self.kp, self.kd = c.ct_kp, c.ct_kd
        else:
            raise ValueError(f"law: not a baseline: {c.law!r}")

    def step(self, t, q, qdot, y_r, y_r_dot, diagnostics=True, y_r_ddot=(0.0, 0.0)):
        if self.law == "pd_gravity":
            u = pd_gravity(self.kp, self.kd, self.nominal, q, qdot, y_r, y_r_dot)
        else:
            u = computed_torque(self.kp, self.kd, self.nominal, q, qdot, y_r, y_r_dot,
                                y_r_ddot)
        u = (float(u[0]), float(u[1]))
        if not diagnostics:
            return u, None
        z1 = (q[0] - y_r[0], q[1] - y_r[1])
        return u, (*z1, *z1, *([0.0] * 10), 0.0, 0.0, 1.0)


def make_law(config):
    """The law ``controller.law`` names: AdaptiveNNController or a baseline."""
    if config.law == "adaptive_nn":
        from adaptive_nn_controller.law import AdaptiveNNController
        return AdaptiveNNController(config)
    return BaselineController(config)
