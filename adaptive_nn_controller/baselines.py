"""Two baseline laws to compare the paper's with (not in the paper).

Both use a nominal model M̂, Ĉ, Ĝ (``controller.nominal.*``, the plant's values
unless set off them) through the plant's own compiled functions of
eqs. (68)–(70) (``core.dynamics``); neither knows the delayed term T(q_d) or
the disturbance Jᵀ p.  With z1 = q − y_r (eq. (5)) and ż1 = q̇ − ẏ_r:

- PD with gravity compensation: u = −K_p z1 − K_d ż1 + Ĝ(q);
- computed torque: u = M̂(q)(ÿ_r − K_d ż1 − K_p z1) + Ĉ(q, q̇) q̇ + Ĝ(q).

Both are static (no state) and publish z1 as their diagnostics.
``PD_GRAVITY`` and ``COMPUTED_TORQUE`` are the laws of ``core.law_interface``
(their gains are in the controller's own table, ``controller.<law>.kp``/``kd``).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from delayed_arm_sim.core.dynamics import (
    ARM_SIZE,
    ArmParameters,
    coriolis_matrix,
    gravity_vector,
    inertia_matrix,
)
from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.law_interface import STEP

#: Layout of the baseline parameter vector B: K_p (2), K_d (2), then M̂, Ĉ, Ĝ's arm.
KP, KD, ARM = 0, 2, 4
B_SIZE = ARM + ARM_SIZE


def _params_of(law: str):
    def params(config) -> np.ndarray:
        """B of the controller's config: the law's K_p, K_d and the nominal arm."""
        B = np.zeros(B_SIZE)
        B[KP:KP + 2] = getattr(config, f"{law}_kp")
        B[KD:KD + 2] = getattr(config, f"{law}_kd")
        B[ARM:] = ArmParameters(*config.nominal).constants
        return B
    return params


def no_state(config) -> np.ndarray:
    return np.zeros(0)


@njit(signature=STEP)
def pd_gravity(S, B, t, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out):
    """u = −K_p z1 − K_d ż1 + Ĝ(q)."""
    g1, g2 = gravity_vector(B[ARM:], q1, q2)
    out[0] = -B[KP] * (q1 - y1) - B[KD] * (v1 - yd1) + g1
    out[1] = -B[KP + 1] * (q2 - y2) - B[KD + 1] * (v2 - yd2) + g2
    out[2], out[3] = q1 - y1, q2 - y2


@njit(signature=STEP)
def computed_torque(S, B, t, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out):
    """u = M̂(q)(ÿ_r − K_d ż1 − K_p z1) + Ĉ(q, q̇) q̇ + Ĝ(q)."""
    arm = B[ARM:]
    a1 = ydd1 - B[KD] * (v1 - yd1) - B[KP] * (q1 - y1)
    a2 = ydd2 - B[KD + 1] * (v2 - yd2) - B[KP + 1] * (q2 - y2)
    m11, m12, m22 = inertia_matrix(arm, q2)
    c11, c12, c21, c22 = coriolis_matrix(arm, q2, v1, v2)
    g1, g2 = gravity_vector(arm, q1, q2)
    out[0] = m11 * a1 + m12 * a2 + c11 * v1 + c12 * v2 + g1
    out[1] = m12 * a1 + m22 * a2 + c21 * v1 + c22 * v2 + g2
    out[2], out[3] = q1 - y1, q2 - y2


PD_GRAVITY, COMPUTED_TORQUE = (
    SimpleNamespace(PARAMETERS={}, params=_params_of(name), state=no_state, step=step,
                    DIAGNOSTIC_LABELS=("z1.joint1", "z1.joint2"))
    for name, step in (("pd_gravity", pd_gravity), ("computed_torque", computed_torque)))
