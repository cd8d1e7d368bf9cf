"""Two baseline laws to compare the paper's with (issue 11; not in the paper).

Both use a nominal model M̂, Ĉ, Ĝ (``controller.nominal.*``, the plant's values
unless set off them) through the plant's own compiled functions of
eqs. (68)–(70) (``core.dynamics``); neither knows the delayed term T(q_d) or
the disturbance Jᵀ p.  With z1 = q − y_r (eq. (5)) and ż1 = q̇ − ẏ_r:

- PD with gravity compensation: u = −K_p z1 − K_d ż1 + Ĝ(q);
- computed torque: u = M̂(q)(ÿ_r − K_d ż1 − K_p z1) + Ĉ(q, q̇) q̇ + Ĝ(q).

Both are static: a sample's command depends on that sample alone.
``baseline_step`` fills ``out`` as ``law.law_step`` does (u1, u2, then the
diagnostics of ``DIAGNOSTIC_LABELS``: z1 and z̃1 = z1, the adaptive law's other
signals zero, Y = 1), so the closed loop and the node handle both alike.
"""

from __future__ import annotations

import numpy as np

from adaptive_nn_controller.law import OUT_SIZE
from delayed_arm_sim.core.dynamics import (
    ARM_SIZE,
    ArmParameters,
    coriolis_matrix,
    gravity_vector,
    inertia_matrix,
)
from delayed_arm_sim.core.jit import njit

#: controller.law as the compiled loop takes it.
LAW_ADAPTIVE_NN, LAW_PD_GRAVITY, LAW_COMPUTED_TORQUE = 0, 1, 2
LAW_CODES = {"adaptive_nn": LAW_ADAPTIVE_NN, "pd_gravity": LAW_PD_GRAVITY,
             "computed_torque": LAW_COMPUTED_TORQUE}
#: Layout of the baseline parameter vector B: K_p (2), K_d (2), then M̂, Ĉ, Ĝ's arm.
KP, KD, ARM = 0, 2, 4
B_SIZE = ARM + ARM_SIZE


def baseline_params(config) -> np.ndarray:
    """B of the controller's ``params.Config`` (the gains of its law; zeros for adaptive_nn)."""
    B = np.zeros(B_SIZE)
    if config.law == "pd_gravity":
        B[KP:KP + 2], B[KD:KD + 2] = config.pd_gravity_kp, config.pd_gravity_kd
    elif config.law == "computed_torque":
        B[KP:KP + 2], B[KD:KD + 2] = config.computed_torque_kp, config.computed_torque_kd
    B[ARM:] = ArmParameters(*config.nominal).constants
    return B


@njit
def pd_gravity(B, q1, q2, v1, v2, y1, y2, yd1, yd2):
    """u = −K_p z1 − K_d ż1 + Ĝ(q)."""
    g1, g2 = gravity_vector(B[ARM:], q1, q2)
    return (-B[KP] * (q1 - y1) - B[KD] * (v1 - yd1) + g1,
            -B[KP + 1] * (q2 - y2) - B[KD + 1] * (v2 - yd2) + g2)


@njit
def computed_torque(B, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2):
    """u = M̂(q)(ÿ_r − K_d ż1 − K_p z1) + Ĉ(q, q̇) q̇ + Ĝ(q)."""
    arm = B[ARM:]
    a1 = ydd1 - B[KD] * (v1 - yd1) - B[KP] * (q1 - y1)
    a2 = ydd2 - B[KD + 1] * (v2 - yd2) - B[KP + 1] * (q2 - y2)
    m11, m12, m22 = inertia_matrix(arm, q2)
    c11, c12, c21, c22 = coriolis_matrix(arm, q2, v1, v2)
    g1, g2 = gravity_vector(arm, q1, q2)
    return (m11 * a1 + m12 * a2 + c11 * v1 + c12 * v2 + g1,
            m12 * a1 + m22 * a2 + c21 * v1 + c22 * v2 + g2)


@njit
def baseline_step(B, law, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out):
    """u_k of law LAW_PD_GRAVITY or LAW_COMPUTED_TORQUE and its diagnostics into ``out``."""
    if law == LAW_PD_GRAVITY:
        u1, u2 = pd_gravity(B, q1, q2, v1, v2, y1, y2, yd1, yd2)
    else:
        u1, u2 = computed_torque(B, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2)
    out[:] = 0.0
    out[0], out[1] = u1, u2
    out[2], out[3] = q1 - y1, q2 - y2          # z1
    out[4], out[5] = q1 - y1, q2 - y2          # z̃1 = z1 (no compensating signal)
    out[OUT_SIZE - 1] = 1.0                    # Y


class BaselineController:
    """``controller.law`` pd_gravity or computed_torque, ``step`` like the adaptive
    law's with ÿ_r added."""

    def __init__(self, config):
        if config.law not in ("pd_gravity", "computed_torque"):
            raise ValueError(f"law: not a baseline: {config.law!r}")
        self.config = config
        self.code = LAW_CODES[config.law]
        self.params = baseline_params(config)
        self.out = np.zeros(OUT_SIZE)
        # compile (or load from the cache) now, not on the first sample
        baseline_step(self.params, self.code, *([0.0] * 10), self.out.copy())

    def set_gains(self, config):
        """New gains (the live parameters); a baseline keeps no state."""
        self.config = config
        self.params = baseline_params(config)

    def step(self, t, q, qdot, y_r, y_r_dot, diagnostics=True, y_r_ddot=(0.0, 0.0)):
        baseline_step(self.params, self.code, q[0], q[1], qdot[0], qdot[1], y_r[0], y_r[1],
                      y_r_dot[0], y_r_dot[1], y_r_ddot[0], y_r_ddot[1], self.out)
        values = self.out.tolist()
        return (values[0], values[1]), (tuple(values[2:]) if diagnostics else None)


def make_law(config):
    """The law ``controller.law`` names: AdaptiveNNController or a baseline."""
    if config.law == "adaptive_nn":
        from adaptive_nn_controller.law import AdaptiveNNController
        return AdaptiveNNController(config)
    return BaselineController(config)
