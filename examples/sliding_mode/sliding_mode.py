"""Slotine and Li's sliding-mode law with a boundary layer, a plug-in law.

With z1 = q − y_r, the sliding variable s = ż1 + Λ z1 and the reference
velocity q̇_ref = ẏ_r − Λ z1, on the controller's nominal model M̂, Ĉ, Ĝ:

    u = M̂(q) q̈_ref + Ĉ(q, q̇) q̇_ref + Ĝ(q) − K_D s − k sat(s / φ)

sat clips to [−1, 1]: inside the boundary layer |s| < φ the switching term
is linear, so u does not chatter.  Diagnostics: s per joint.
"""

import numpy as np

from delayed_arm_sim.core.dynamics import (
    ArmParameters,
    coriolis_matrix,
    gravity_vector,
    inertia_matrix,
)
from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.law_interface import STEP

PARAMETERS = {
    "lam": {"type": "pair", "default": [19.0, 19.0], "bounds": "> 0", "unit": "1/s",
            "live": True, "text": "Λ, the sliding surface s = ż1 + Λ z1"},
    "kd": {"type": "pair", "default": [99.5, 74.5], "bounds": ">= 0", "unit": "N m s/rad",
           "live": True, "text": "K_D, damping on s"},
    "k": {"type": "pair", "default": [5.0, 5.0], "bounds": ">= 0", "unit": "N m",
          "live": True, "text": "k, the switching gain"},
    "phi": {"type": "pair", "default": [0.05, 0.05], "bounds": "> 0", "unit": "rad/s",
            "live": True, "text": "φ, the boundary layer's width"},
}
DIAGNOSTIC_LABELS = ("s.joint1", "s.joint2")
ARM = 8  # params: Λ, K_D, k, φ (two each), then the nominal arm


def params(config):
    gains = [*config.lam, *config.kd, *config.k, *config.phi]
    return np.array(gains + list(ArmParameters(*config.nominal).constants))


def state(config):
    return np.zeros(0)  # a static law


@njit
def sat(x):
    return max(-1.0, min(1.0, x))


@njit(signature=STEP)
def step(S, C, t, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out):
    arm = C[ARM:]
    e1, e2, de1, de2 = q1 - y1, q2 - y2, v1 - yd1, v2 - yd2
    s1, s2 = de1 + C[0] * e1, de2 + C[1] * e2
    r1, r2 = yd1 - C[0] * e1, yd2 - C[1] * e2          # q̇_ref
    a1, a2 = ydd1 - C[0] * de1, ydd2 - C[1] * de2      # q̈_ref
    m11, m12, m22 = inertia_matrix(arm, q2)
    c11, c12, c21, c22 = coriolis_matrix(arm, q2, v1, v2)
    g1, g2 = gravity_vector(arm, q1, q2)
    out[0] = (m11 * a1 + m12 * a2 + c11 * r1 + c12 * r2 + g1
              - C[2] * s1 - C[4] * sat(s1 / C[6]))
    out[1] = (m12 * a1 + m22 * a2 + c21 * r1 + c22 * r2 + g2
              - C[3] * s2 - C[5] * sat(s2 / C[7]))
    out[2], out[3] = s1, s2
