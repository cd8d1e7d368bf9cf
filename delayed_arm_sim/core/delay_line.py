"""The variable transport delay y_i(t) = q_i(t − ϑ_i(t)) on the plant's own history.

Like Simulink's Variable Transport Delay ("variable time delay" mode): the
input is sampled on the integrator's uniform grid t_j = j·h into a ring
buffer sized for ϑ_max, and read back with linear interpolation.  Before
t = 0 the history is the initial state q(0).  A query newer than the last
stored sample (ϑ shorter than a step) interpolates towards the state of the
integrator stage being evaluated, so ϑ = 0 gives q(t) exactly.  Memory is
fixed at construction: ceil(ϑ_max / h) + 3 samples per joint.
"""

from __future__ import annotations

import math


class VariableDelayLine:
    """History of (q1, q2) on t_j = j·h, j = 0, 1, ...; sample 0 is q(0)."""

    __slots__ = ("h", "capacity", "initial", "_q1", "_q2", "_count")

    def __init__(self, sample_period: float, max_delay: float, initial):
        if not sample_period > 0:
            raise ValueError("sample_period must be positive")
        self.h = float(sample_period)
        self.capacity = math.ceil(max_delay / self.h) + 3
        self.initial = (float(initial[0]), float(initial[1]))
        self._q1 = [self.initial[0]] * self.capacity
        self._q2 = [self.initial[1]] * self.capacity
        self._count = 1          # sample 0, q(0), is stored

    @property
    def last_time(self) -> float:
        return (self._count - 1) * self.h

    def push(self, q1: float, q2: float) -> None:
        """Store the sample at t_n = n·h, n = number of samples stored so far."""
        j = self._count % self.capacity
        self._q1[j] = q1
        self._q2[j] = q2
        self._count += 1

    def read(self, joint: int, t_query: float, t_now: float, q_now: float) -> float:
        """q_joint(t_query), joint 0 or 1; (t_now, q_now) is the stage being evaluated."""
        if t_query <= 0.0:
            return self.initial[joint]
        ring = self._q1 if joint == 0 else self._q2
        n_last = self._count - 1
        t_last = n_last * self.h
        if t_query >= t_last:
            last = ring[n_last % self.capacity]
            if t_now <= t_last:
                return last
            w = (t_query - t_last) / (t_now - t_last)
            return last + (q_now - last) * w if w < 1.0 else q_now
        x = t_query / self.h
        j = round(x)
        if abs(x - j) > 1e-9:              # between samples (else: on one, exactly)
            j = int(x)
        if j < self._count - self.capacity:
            raise ValueError(f"delay line: t = {t_query} is older than the history kept "
                             f"(max delay {(self.capacity - 3) * self.h} s)")
        w = x - j
        cap = self.capacity
        a = ring[j % cap]
        return a + (ring[(j + 1) % cap] - a) * w if w > 1e-9 else a
