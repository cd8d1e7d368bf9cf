"""Steps the delayed arm: fixed-step RK4, input held over each control period.

The controller's u_k is held constant on [t_k, t_k + T_s) (zero-order hold,
docs/MODEL.md "Sampling") while RK4 integrates with ``substeps`` steps of
h = T_s / substeps.  Each step's end state is stored in the delay line, whose
grid is therefore the integrator's.  Time is k · T_s from integer
nanoseconds, so it never drifts.  Scalar arithmetic, no per-step allocation
beyond Python floats.
"""

from __future__ import annotations

import math

from delayed_arm_sim.core.arm_model import DelayedArmModel
from delayed_arm_sim.core.delay_line import VariableDelayLine
from delayed_arm_sim.core.timebase import NS_PER_S


class DivergenceError(RuntimeError):
    """The state left the finite, bounded region: the run cannot go on."""


class PlantSimulator:
    """The plant's state at t_k = k · T_s and the step to t_{k+1}."""

    def __init__(self, config, model: DelayedArmModel | None = None):
        self.config = config
        self.model = model or DelayedArmModel.from_config(config)
        self.period_ns = config.control_period_ns
        self.period = self.period_ns / NS_PER_S
        self.substeps = config.substeps
        self.h = self.period / self.substeps
        self.max_speed = config.max_speed
        lim = config.effort_limit
        self._limit = (lim[0] or math.inf, lim[1] or math.inf)
        self.k = 0
        q1, q2 = config.initial_position
        v1, v2 = config.initial_velocity
        self.state = (q1, q2, v1, v2)
        self.effort = (0.0, 0.0)          # the torque held on the joints
        self.history = VariableDelayLine(self.h, config.delay_max, config.initial_position)

    @property
    def t_ns(self) -> int:
        return self.k * self.period_ns

    @property
    def t(self) -> float:
        return self.k * self.period

    def hold(self, u1: float, u2: float):
        """The torque the joints get for u: clamped to the effort limit, if any."""
        if not (math.isfinite(u1) and math.isfinite(u2)):
            raise DivergenceError(f"plant diverged at t = {self.t:.4f} s: "
                                  f"non-finite command ({u1}, {u2})")
        l1, l2 = self._limit
        return (max(-l1, min(l1, u1)), max(-l2, min(l2, u2)))

    def step(self, u1: float, u2: float):
        """Integrate over [t_k, t_k + T_s) with u held; returns the new state."""
        u1, u2 = self.effort = self.hold(u1, u2)
        try:
            state = self._integrate(u1, u2)
        except (ValueError, OverflowError, ZeroDivisionError) as exc:
            # a stage overflowed (math.cos(inf), ...) before the end-of-step guard
            raise DivergenceError(f"plant diverged at t = {self.t:.4f} s: "
                                  f"state overflowed within the step ({exc})") from None
        self.k += 1
        self.state = state
        self._guard(*state)
        return state

    def _integrate(self, u1: float, u2: float):
        """RK4 over the control period, ``substeps`` steps of h, u held."""
        f = self.model.derivatives
        exogenous = self.model.exogenous     # ϑ(t), p(t): once per distinct stage time
        hist = self.history
        h = self.h
        h2 = 0.5 * h
        q1, q2, v1, v2 = self.state
        t = self.k * self.period
        e0 = exogenous(t)
        for _ in range(self.substeps):
            a1, a2, a3, a4 = f(t, q1, q2, v1, v2, u1, u2, hist, e0)
            tm = t + h2
            em = exogenous(tm)
            b1, b2, b3, b4 = f(tm, q1 + h2 * a1, q2 + h2 * a2, v1 + h2 * a3, v2 + h2 * a4,
                               u1, u2, hist, em)
            c1, c2, c3, c4 = f(tm, q1 + h2 * b1, q2 + h2 * b2, v1 + h2 * b3, v2 + h2 * b4,
                               u1, u2, hist, em)
            t += h
            e0 = exogenous(t)
            d1, d2, d3, d4 = f(t, q1 + h * c1, q2 + h * c2, v1 + h * c3, v2 + h * c4,
                               u1, u2, hist, e0)
            s = h / 6.0
            q1 += s * (a1 + 2.0 * (b1 + c1) + d1)
            q2 += s * (a2 + 2.0 * (b2 + c2) + d2)
            v1 += s * (a3 + 2.0 * (b3 + c3) + d3)
            v2 += s * (a4 + 2.0 * (b4 + c4) + d4)
            hist.push(q1, q2)
        return q1, q2, v1, v2

    def _guard(self, q1, q2, v1, v2):
        """Divergence guard: a non-finite state or |q̇_i| beyond max_speed."""
        if not (math.isfinite(q1 + q2 + v1 + v2)):
            raise DivergenceError(f"plant diverged at t = {self.t:.4f} s: "
                                  f"non-finite state {self.state}")
        if abs(v1) > self.max_speed or abs(v2) > self.max_speed:
            raise DivergenceError(
                f"plant diverged at t = {self.t:.4f} s: joint speed "
                f"{max(abs(v1), abs(v2)):.4g} rad/s beyond max_speed {self.max_speed} rad/s")
