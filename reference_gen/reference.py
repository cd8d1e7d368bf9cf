"""y_r(t) with ẏ_r and ÿ_r exact, assumption 1 and docs/MODEL.md "Reference".

y_r,i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i); the paper's is
y_r = [1.5 sin t, 1.5 cos t].  The sinusoid itself is the compiled one the
plant uses for p(t) and ϑ(t) (``delayed_arm_sim.core.signals``); on the
control grid t_k = (k · T_s in integer ns) / 1e9.
"""

from __future__ import annotations

import numpy as np

from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.signals import Sinusoid, sinusoid_with_derivatives


@njit
def reference_at_step(s, period_ns, k):
    """(y_r1, y_r2, ẏ_r1, ẏ_r2, ÿ_r1, ÿ_r2) at t_k = k T_s; ``s`` the sinusoid array."""
    return sinusoid_with_derivatives(s, (k * period_ns) / 1e9)


@njit
def reference_chunk(s, period_ns, first_step, out):
    """Rows j of ``out`` (points × 6) = ``reference_at_step`` of first_step + j."""
    for j in range(out.shape[0]):
        out[j, 0], out[j, 1], out[j, 2], out[j, 3], out[j, 4], out[j, 5] = \
            reference_at_step(s, period_ns, first_step + j)


class ReferenceTrajectory:
    """Samples of (y_r, ẏ_r, ÿ_r) on the control grid t_k = k · T_s."""

    def __init__(self, config):
        self.signal = Sinusoid.from_config(config.signal)
        self.array = self.signal.array
        self.period_ns = config.control_period_ns
        # compile (or load from the cache) now, not on the first message
        reference_chunk(self.array, self.period_ns, 0, np.empty((1, 6)))

    def sample(self, t: float):
        """(y_r, ẏ_r, ÿ_r) at t, each a pair [joint 1, joint 2]."""
        return self.signal.with_derivatives(t)

    def at_step(self, k: int):
        y1, y2, d1, d2, dd1, dd2 = reference_at_step(self.array, self.period_ns, k)
        return (y1, y2), (d1, d2), (dd1, dd2)

    def chunk_array(self, first_step: int, points: int) -> np.ndarray:
        """The samples of steps first_step .. first_step + points − 1, (points × 6)."""
        out = np.empty((points, 6))
        reference_chunk(self.array, self.period_ns, first_step, out)
        return out

    def chunk(self, first_step: int, points: int):
        """The same as (y_r, ẏ_r, ÿ_r) pairs per point (one /reference message)."""
        return [((r[0], r[1]), (r[2], r[3]), (r[4], r[5]))
                for r in self.chunk_array(first_step, points).tolist()]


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
