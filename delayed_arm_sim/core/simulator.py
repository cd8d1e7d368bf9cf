"""The plant stepped on the control grid: RK4 with the input held (zero-order hold).

docs/MODEL.md "Sampling": u_k is held over [t_k, t_k + T_s); the continuous model
is integrated by classical RK4 with ``substeps`` fixed steps of
h = T_s / substeps.  Each step's end state is stored in the delay line, whose
grid is therefore the integrator's.  Time is k · T_s (k counted exactly), so
it never drifts.

``plant_step(X, P, u1, u2)`` is the compiled step on the plant's state array
X (layout below: q, q̇, the held torque, k, and the delay line) and its
parameter array P (``arm_model.plant_params``); it returns a status, and
``divergence_message`` turns a non-zero one into the guard's one-line text.
``PlantSimulator`` holds X and P for the plant node and the tests.
"""

from __future__ import annotations

import math

import numpy as np

from delayed_arm_sim.core.arm_model import (
    DELAY_ON,
    LIMIT,
    MAX_SPEED,
    PERIOD,
    STEP,
    SUBSTEPS,
    DelayedArmModel,
    delayed_positions,
    derivatives,
    exogenous,
)
from delayed_arm_sim.core.delay_line import (
    VariableDelayLine,
    delay_push,
    history_size,
    init_history,
)
from delayed_arm_sim.core.dynamics import inertia_matrix
from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.timebase import ns_to_seconds

#: Layout of X: q1, q2, q̇1, q̇2, the held torque (2), k, then the delay line.
Q1, Q2, V1, V2, EFFORT, K = 0, 1, 2, 3, 4, 6
HISTORY = 8

#: plant_step's status: 0 stepped; otherwise what the divergence guard saw.
OK, NONFINITE_COMMAND, DOMAIN_ERROR, RANGE_ERROR, ZERO_DIVISION, NONFINITE_STATE, \
    OVERSPEED = range(7)
#: What CPython's math raised where compiled code gives inf or NaN (same text).
_OVERFLOW_TEXT = {DOMAIN_ERROR: "math domain error", RANGE_ERROR: "math range error",
                  ZERO_DIVISION: "float division by zero"}


class DivergenceError(RuntimeError):
    """The state left the finite, bounded region: the run cannot go on."""


def plant_state(config) -> np.ndarray:
    """X at t_0 = 0 for the plant's ``params.Config``."""
    h = ns_to_seconds(config.control_period_ns) / config.substeps
    X = np.zeros(HISTORY + history_size(h, config.delay_max))
    X[Q1], X[Q2] = config.initial_position
    X[V1], X[V2] = config.initial_velocity
    init_history(X[HISTORY:], h, config.delay_max, config.initial_position)
    return X


@njit
def stage_fault(P, hist, t, q1, q2, th1, th2):
    """For a stage whose derivative came out non-finite: what CPython's ``math``
    would have raised on the way (DOMAIN_ERROR for sin/cos of ±inf, RANGE_ERROR
    for an overflowing exp, ZERO_DIVISION for det M = 0), or OK."""
    if P[DELAY_ON] != 0.0:
        qd1, qd2 = delayed_positions(hist, t, q1, q2, th1, th2)
        if math.isinf(qd1):
            return DOMAIN_ERROR
        s = qd1 + qd2
        if math.isfinite(s) and math.isinf(math.exp(s)):
            return RANGE_ERROR
        if math.isinf(s):
            return DOMAIN_ERROR
    if math.isinf(q2) or math.isinf(q1) or math.isinf(q1 + q2):
        return DOMAIN_ERROR
    m11, m12, m22 = inertia_matrix(P, q2)
    if m11 * m22 - m12 * m12 == 0.0:
        return ZERO_DIVISION
    return OK


@njit
def rk4_stage(P, hist, t, q1, q2, v1, v2, u1, u2, th1, th2, p1, p2):
    """One RK4 stage: (status, q̇1, q̇2, q̈1, q̈2) at (t, q, q̇), the status a
    fault code where the derivatives are not finite (``stage_fault``), else OK."""
    d1, d2, d3, d4 = derivatives(P, hist, t, q1, q2, v1, v2, u1, u2, th1, th2, p1, p2)
    status = OK
    if not math.isfinite(d3 + d4):
        status = stage_fault(P, hist, t, q1, q2, th1, th2)
    return status, d1, d2, d3, d4


@njit
def rk4_stage_along(P, hist, t, q1, q2, v1, v2, s, k1, k2, k3, k4, u1, u2, th1, th2, p1, p2):
    """The RK4 stage at (t, state + s · k): the state moved ``s`` along the slope
    k of the stage before (``rk4_stage``)."""
    return rk4_stage(P, hist, t, q1 + s * k1, q2 + s * k2, v1 + s * k3, v2 + s * k4,
                     u1, u2, th1, th2, p1, p2)


@njit
def plant_step(X, P, u1, u2):
    """Integrate X over [t_k, t_k + T_s) with u held (clamped to the effort limit);
    RK4, ``substeps`` steps of h, each end state pushed into the delay line."""
    if not (math.isfinite(u1) and math.isfinite(u2)):
        return NONFINITE_COMMAND
    l1, l2 = P[LIMIT], P[LIMIT + 1]
    u1 = max(-l1, min(l1, u1))
    u2 = max(-l2, min(l2, u2))
    X[EFFORT] = u1
    X[EFFORT + 1] = u2
    hist = X[HISTORY:]
    h = P[STEP]
    h2 = 0.5 * h
    q1, q2, v1, v2 = X[Q1], X[Q2], X[V1], X[V2]
    t = X[K] * P[PERIOD]
    th1, th2, p1, p2 = exogenous(P, t)
    for _ in range(int(P[SUBSTEPS])):
        fault, a1, a2, a3, a4 = rk4_stage(P, hist, t, q1, q2, v1, v2, u1, u2,
                                          th1, th2, p1, p2)
        if fault != OK:
            return fault
        tm = t + h2
        mth1, mth2, mp1, mp2 = exogenous(P, tm)
        fault, b1, b2, b3, b4 = rk4_stage_along(P, hist, tm, q1, q2, v1, v2, h2, a1, a2, a3, a4,
                                                u1, u2, mth1, mth2, mp1, mp2)
        if fault != OK:
            return fault
        fault, c1, c2, c3, c4 = rk4_stage_along(P, hist, tm, q1, q2, v1, v2, h2, b1, b2, b3, b4,
                                                u1, u2, mth1, mth2, mp1, mp2)
        if fault != OK:
            return fault
        t += h
        th1, th2, p1, p2 = exogenous(P, t)
        fault, d1, d2, d3, d4 = rk4_stage_along(P, hist, t, q1, q2, v1, v2, h, c1, c2, c3, c4,
                                                u1, u2, th1, th2, p1, p2)
        if fault != OK:
            return fault
        s = h / 6.0
        q1 += s * (a1 + 2.0 * (b1 + c1) + d1)
        q2 += s * (a2 + 2.0 * (b2 + c2) + d2)
        v1 += s * (a3 + 2.0 * (b3 + c3) + d3)
        v2 += s * (a4 + 2.0 * (b4 + c4) + d4)
        delay_push(hist, q1, q2)
    X[K] += 1.0
    X[Q1], X[Q2], X[V1], X[V2] = q1, q2, v1, v2
    # divergence guard: a non-finite state or |q̇_i| beyond max_speed
    if not math.isfinite(q1 + q2 + v1 + v2):
        return NONFINITE_STATE
    if abs(v1) > P[MAX_SPEED] or abs(v2) > P[MAX_SPEED]:
        return OVERSPEED
    return OK


def divergence_message(status: int, X, P, u1: float, u2: float,
                       overflow_text: str | None = None) -> str:
    """The guard's one line for a non-zero ``plant_step`` status (X after the step)."""
    t = int(X[K]) * float(P[PERIOD])
    if status == NONFINITE_COMMAND:
        return f"plant diverged at t = {t:.4f} s: non-finite command ({u1}, {u2})"
    if status in _OVERFLOW_TEXT or overflow_text is not None:
        text = overflow_text or _OVERFLOW_TEXT[status]
        return f"plant diverged at t = {t:.4f} s: state overflowed within the step ({text})"
    state = (float(X[Q1]), float(X[Q2]), float(X[V1]), float(X[V2]))
    if status == NONFINITE_STATE:
        return f"plant diverged at t = {t:.4f} s: non-finite state {state}"
    max_speed = float(P[MAX_SPEED])
    return (f"plant diverged at t = {t:.4f} s: joint speed "
            f"{max(abs(state[2]), abs(state[3])):.4g} rad/s beyond max_speed {max_speed} rad/s")


def checked_step(X, P, u1, u2) -> int:
    """``plant_step``, with the exceptions plain Python raises where compiled code
    gives inf or NaN (NUMBA_DISABLE_JIT=1) turned into DivergenceError."""
    try:
        status = plant_step(X, P, u1, u2)
    except (ValueError, OverflowError, ZeroDivisionError) as exc:
        raise DivergenceError(divergence_message(DOMAIN_ERROR, X, P, u1, u2, str(exc))) from None
    if status != OK:
        raise DivergenceError(divergence_message(status, X, P, u1, u2))
    return status


class PlantSimulator:
    """The plant's state at t_k = k · T_s and the step to t_{k+1}."""

    def __init__(self, config):
        self.config = config
        self.model = DelayedArmModel(config)
        self.params = self.model.params
        self.X = plant_state(config)
        self.period_ns = config.control_period_ns
        self.period = float(self.params[PERIOD])
        self.history = VariableDelayLine.__new__(VariableDelayLine)   # a view of X's line
        self.history.hist = self.X[HISTORY:]
        self.history.h = float(self.params[STEP])
        self.history.capacity = int(self.history.hist[2])
        self.history.initial = tuple(config.initial_position)
        # compile (or load from the cache) now, not on the first sample
        plant_step(self.X.copy(), self.params, 0.0, 0.0)

        self._read()

    def _read(self):
        """state, effort and k as Python numbers, read once per step from X."""
        values = self.X[:K + 1].tolist()
        self.state = (values[0], values[1], values[2], values[3])   # q1, q2, q̇1, q̇2 at t_k
        self.effort = (values[4], values[5])     # the torque held on the joints
        self.k = int(values[6])

    @property
    def t_ns(self) -> int:
        return self.k * self.period_ns

    @property
    def t(self) -> float:
        return self.k * self.period

    def step(self, u1: float, u2: float):
        """Integrate over [t_k, t_k + T_s) with u held; returns the new state.
        Raises DivergenceError (one line) when the guard fires."""
        try:
            checked_step(self.X, self.params, u1, u2)
        finally:
            self._read()
        return self.state
