"""The delayed arm as a model: state derivatives given input, time and history.

The model (eq. (67) with the delays and the disturbance of docs/MODEL.md) is kept
apart from what steps it (``simulator.plant_step``), as python-control and
Drake keep a system apart from its integrator.  Its parameters are one
float64 array ``P`` (``plant_params``, layout below) built once from a
the plant's ``params.Config``; it also carries the integrator's few numbers, so
that the compiled step takes one state array and this one array.
"""

from __future__ import annotations

import math

import numpy as np

from delayed_arm_sim.core.delay_line import delay_read
from delayed_arm_sim.core.dynamics import ARM_SIZE, ArmParameters, delay_term, forward_dynamics
from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.signals import (
    SINUSOID_SIZE,
    ClampedSinusoid,
    Sinusoid,
    clamped_sinusoid,
    sinusoid,
    sinusoid_array_of,
)
from delayed_arm_sim.core.timebase import ns_to_seconds

# Layout of P: the arm's constants first (so P serves as ``arm`` itself), then
# ϑ(t) and ϑ_max, the delay-term switch, p(t), and the integrator's numbers.
DELAY = ARM_SIZE                          # ϑ(t): a sinusoid (8 entries)
DELAY_MAX = DELAY + SINUSOID_SIZE         # ϑ_max, the clamp of reading 1
DELAY_ON = DELAY_MAX + 1                  # 1.0: T(q_d) of eq. (72); 0.0: T = 0
DISTURBANCE = DELAY_ON + 1                # p(t): a sinusoid (8 entries)
PERIOD = DISTURBANCE + SINUSOID_SIZE      # T_s, s
STEP = PERIOD + 1                         # h = T_s / substeps
SUBSTEPS = STEP + 1
MAX_SPEED = SUBSTEPS + 1                  # divergence guard on |q̇_i|
LIMIT = MAX_SPEED + 1                     # |u_i| clamp (2 entries; inf: none)
PLANT_PARAMS_SIZE = LIMIT + 2


def plant_params(config) -> np.ndarray:
    """P of the plant's ``params.Config``."""
    P = np.zeros(PLANT_PARAMS_SIZE)
    P[:ARM_SIZE] = ArmParameters.from_config(config).constants
    P[DELAY:DELAY + SINUSOID_SIZE] = sinusoid_array_of(config.delay)
    P[DELAY_MAX] = config.delay_max
    P[DELAY_ON] = 1.0 if config.delay_term else 0.0
    P[DISTURBANCE:DISTURBANCE + SINUSOID_SIZE] = sinusoid_array_of(config.disturbance)
    period = ns_to_seconds(config.control_period_ns)
    P[PERIOD] = period
    P[STEP] = period / config.substeps
    P[SUBSTEPS] = config.substeps
    P[MAX_SPEED] = config.max_speed
    P[LIMIT] = config.effort_limit[0] or math.inf
    P[LIMIT + 1] = config.effort_limit[1] or math.inf
    return P


@njit
def exogenous(P, t):
    """(ϑ1, ϑ2, p1, p2) at t: the delays and the disturbance, functions of t alone."""
    if P[DELAY_ON] != 0.0:
        th1, th2 = clamped_sinusoid(P[DELAY:DELAY + SINUSOID_SIZE], P[DELAY_MAX], t)
    else:
        th1, th2 = 0.0, 0.0
    p1, p2 = sinusoid(P[DISTURBANCE:DISTURBANCE + SINUSOID_SIZE], t)
    return th1, th2, p1, p2


@njit
def delayed_positions(hist, t, q1, q2, th1, th2):
    """q_d = (q1(t − ϑ1(t)), q2(t − ϑ2(t))), docs/MODEL.md "time-varying delays"."""
    return delay_read(hist, 0, t - th1, t, q1), delay_read(hist, 1, t - th2, t, q2)


@njit
def derivatives(P, hist, t, q1, q2, v1, v2, u1, u2, th1, th2, p1, p2):
    """(q̇1, q̇2, q̈1, q̈2) of eq. (67), with (ϑ, p) = ``exogenous(P, t)``."""
    if P[DELAY_ON] != 0.0:
        qd1, qd2 = delayed_positions(hist, t, q1, q2, th1, th2)
        T1, T2 = delay_term(qd1, qd2)
    else:
        T1, T2 = 0.0, 0.0
    qdd1, qdd2 = forward_dynamics(P, q1, q2, v1, v2, u1, u2, T1, T2, p1, p2)
    return v1, v2, qdd1, qdd2


def delay_signal(config) -> ClampedSinusoid | None:
    """ϑ(t) of the plant's ``params.Config`` (docs/MODEL.md reading 1); None when the
    delay term is off (ϑ = 0)."""
    if not config.delay_term:
        return None
    delay = config.delay
    return ClampedSinusoid(delay.amplitude, delay.frequency, delay.phase, delay.offset,
                           config.delay_max)


class DelayedArmModel:
    """ẋ = f(t, x, u, history) with x = (q1, q2, q̇1, q̇2), for Python callers."""

    def __init__(self, config):
        self.params = plant_params(config)
        self.arm = ArmParameters.from_config(config)
        self.delays = delay_signal(config)                 # None: delay term off (T = 0)
        self.disturbance = Sinusoid.from_config(config.disturbance)

    @classmethod
    def from_config(cls, config) -> "DelayedArmModel":
        return cls(config)

    def delayed_positions(self, t, q1, q2, history):
        th1, th2, _, _ = exogenous(self.params, t)
        return delayed_positions(history.hist, t, q1, q2, th1, th2)

    def exogenous(self, t):
        return exogenous(self.params, t)

    def derivatives(self, t, q1, q2, qd1, qd2, u1, u2, history):
        """(q̇1, q̇2, q̈1, q̈2) at t."""
        return derivatives(self.params, history.hist, t, q1, q2, qd1, qd2, u1, u2,
                           *exogenous(self.params, t))
