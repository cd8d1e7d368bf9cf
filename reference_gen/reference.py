"""y_r(t) with ẏ_r and ÿ_r exact, assumption 1 and docs/MODEL.md "Reference".

y_r,i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i); the paper's is
y_r = [1.5 sin t, 1.5 cos t].  The sinusoid itself is the one the plant uses
for p(t) and ϑ(t) (``delayed_arm_sim.core.signals``).
"""

from __future__ import annotations

from delayed_arm_sim.core.signals import Sinusoid
from delayed_arm_sim.core.timebase import NS_PER_S


class ReferenceTrajectory:
    """Samples of (y_r, ẏ_r, ÿ_r) on the control grid t_k = k · T_s."""

    def __init__(self, config):
        self.signal = Sinusoid.from_config(config.signal)
        self.period_ns = config.control_period_ns

    def sample(self, t: float):
        """(y_r, ẏ_r, ÿ_r) at t, each a pair [joint 1, joint 2]."""
        return self.signal.with_derivatives(t)

    def at_step(self, k: int):
        return self.signal.with_derivatives(k * self.period_ns / NS_PER_S)

    def chunk(self, first_step: int, points: int):
        """The samples of steps first_step .. first_step + points − 1 (one /reference message)."""
        return [self.at_step(first_step + j) for j in range(points)]


class PreviewSchedule:
    """Which /reference messages are due: chunks of ``points`` samples, published
    until they reach ``lookahead`` past the latest /clock (the node's policy,
    shared with the headless run so both write the same messages)."""

    def __init__(self, period_ns: int, points: int, lookahead_ns: int):
        self.period_ns, self.points, self.lookahead_ns = period_ns, points, lookahead_ns
        self.next_step = 0               # first step not yet published

    def due(self, clock_ns: int):
        """First steps of the chunks to publish now, in order."""
        horizon = clock_ns + self.lookahead_ns
        while self.next_step * self.period_ns < horizon:
            yield self.next_step
            self.next_step += self.points
