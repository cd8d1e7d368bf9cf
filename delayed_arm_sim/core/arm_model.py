"""The delayed arm as a model: state derivatives given input, time and history.

The model (eq. (67) with the delays and the disturbance of docs/MODEL.md) is kept
apart from what steps it (``simulator.PlantSimulator``), as python-control and
Drake keep a system apart from its integrator.
"""

from __future__ import annotations

from delayed_arm_sim.core.delay_line import VariableDelayLine
from delayed_arm_sim.core.dynamics import ArmParameters, delay_term, forward_dynamics
from delayed_arm_sim.core.signals import ClampedSinusoid, Sinusoid


class DelayedArmModel:
    """ẋ = f(t, x, u, history) with x = (q1, q2, q̇1, q̇2)."""

    def __init__(self, arm: ArmParameters, delays: ClampedSinusoid | None,
                 disturbance: Sinusoid):
        self.arm = arm
        self.delays = delays          # None: delay term off (T = 0)
        self.disturbance = disturbance

    @classmethod
    def from_config(cls, c) -> "DelayedArmModel":
        d = c.delay
        delays = (ClampedSinusoid(d.amplitude, d.frequency, d.phase, d.offset, c.delay_max)
                  if c.delay_term else None)
        return cls(ArmParameters.from_config(c), delays, Sinusoid.from_config(c.disturbance))

    def delayed_positions(self, t, q1, q2, history: VariableDelayLine, delays=None):
        """q_d = (q1(t − ϑ1(t)), q2(t − ϑ2(t))), docs/MODEL.md "time-varying delays"."""
        th1, th2 = delays or self.delays.value(t)
        return history.read(0, t - th1, t, q1), history.read(1, t - th2, t, q2)

    def exogenous(self, t):
        """(ϑ1, ϑ2, p1, p2) at t: the delays and the disturbance, functions of t alone."""
        th1, th2 = self.delays.value(t) if self.delays is not None else (0.0, 0.0)
        return (th1, th2, *self.disturbance.value(t))

    def derivatives(self, t, q1, q2, qd1, qd2, u1, u2, history: VariableDelayLine,
                    exogenous=None):
        """(q̇1, q̇2, q̈1, q̈2); ``exogenous`` is ``self.exogenous(t)`` if already known."""
        th1, th2, p1, p2 = exogenous or self.exogenous(t)
        if self.delays is None:
            T1 = T2 = 0.0
        else:
            T1, T2 = delay_term(*self.delayed_positions(t, q1, q2, history, (th1, th2)))
        qdd1, qdd2 = forward_dynamics(self.arm, q1, q2, qd1, qd2, u1, u2, T1, T2, p1, p2)
        return qd1, qd2, qdd1, qdd2
