"""The variable transport delay y_i(t) = q_i(t − ϑ_i(t)) on the plant's own history.

Like Simulink's Variable Transport Delay ("variable time delay" mode): the
input is sampled on the integrator's uniform grid t_j = j·h into a ring
buffer sized for ϑ_max, and read back with linear interpolation.  Before
t = 0 the history is the initial state q(0).  A query newer than the last
stored sample (ϑ shorter than a step) interpolates towards the state of the
integrator stage being evaluated, so ϑ = 0 gives q(t) exactly.  Memory is
fixed at construction: ceil(ϑ_max / h) + 3 samples per joint.

The whole line is one float64 array ``hist`` (layout below) that the
compiled ``delay_push`` / ``delay_read`` work on in place; the plant keeps
it inside its state array.  ``VariableDelayLine`` holds one for Python.
"""

from __future__ import annotations

import math

import numpy as np

from delayed_arm_sim.core.jit import njit

#: Layout of a history array: h, samples stored, capacity, q(0), then the two rings.
STEP, COUNT, CAPACITY, INITIAL1, INITIAL2, RING = range(6)


def history_capacity(sample_period: float, max_delay: float) -> int:
    return math.ceil(max_delay / sample_period) + 3


def history_size(sample_period: float, max_delay: float) -> int:
    return RING + 2 * history_capacity(sample_period, max_delay)


def init_history(hist, sample_period: float, max_delay: float, initial) -> None:
    """Fill ``hist`` (of ``history_size``) for t_0 = 0 with sample 0 = q(0)."""
    if not sample_period > 0:
        raise ValueError("sample_period must be positive")
    cap = history_capacity(sample_period, max_delay)
    hist[STEP] = sample_period
    hist[COUNT] = 1                      # sample 0, q(0), is stored
    hist[CAPACITY] = cap
    hist[INITIAL1], hist[INITIAL2] = float(initial[0]), float(initial[1])
    hist[RING:RING + cap] = hist[INITIAL1]
    hist[RING + cap:RING + 2 * cap] = hist[INITIAL2]


@njit
def delay_push(hist, q1, q2):
    """Store the sample at t_n = n·h, n = number of samples stored so far."""
    count = int(hist[COUNT])
    cap = int(hist[CAPACITY])
    j = count % cap
    hist[RING + j] = q1
    hist[RING + cap + j] = q2
    hist[COUNT] = count + 1


@njit
def delay_read(hist, joint, t_query, t_now, q_now):
    """q_joint(t_query), joint 0 or 1; (t_now, q_now) is the stage being evaluated.
    NaN for a t_query older than the history kept."""
    if t_query <= 0.0:
        return hist[INITIAL1 + joint]
    h = hist[STEP]
    count = int(hist[COUNT])
    cap = int(hist[CAPACITY])
    ring = RING + joint * cap
    n_last = count - 1
    t_last = n_last * h
    if t_query >= t_last:
        last = hist[ring + n_last % cap]
        if t_now <= t_last:
            return last
        w = (t_query - t_last) / (t_now - t_last)
        return last + (q_now - last) * w if w < 1.0 else q_now
    x = t_query / h
    j = int(math.floor(x + 0.5))
    if abs(x - j) > 1e-9:              # between samples (else: on one, exactly)
        j = int(x)
    if j < count - cap:
        return math.nan
    w = x - j
    a = hist[ring + j % cap]
    return a + (hist[ring + (j + 1) % cap] - a) * w if w > 1e-9 else a


class VariableDelayLine:
    """History of (q1, q2) on t_j = j·h, j = 0, 1, ...; sample 0 is q(0)."""

    def __init__(self, sample_period: float, max_delay: float, initial):
        if not sample_period > 0:
            raise ValueError("sample_period must be positive")
        self.hist = np.empty(history_size(sample_period, max_delay))
        init_history(self.hist, sample_period, max_delay, initial)
        self.h = float(sample_period)
        self.capacity = int(self.hist[CAPACITY])
        self.initial = (float(initial[0]), float(initial[1]))

    @property
    def count(self) -> int:
        return int(self.hist[COUNT])

    @property
    def last_time(self) -> float:
        return (self.count - 1) * self.h

    def push(self, q1: float, q2: float) -> None:
        delay_push(self.hist, q1, q2)

    def read(self, joint: int, t_query: float, t_now: float, q_now: float) -> float:
        value = delay_read(self.hist, joint, t_query, t_now, q_now)
        if math.isnan(value) and t_query > 0.0 and t_query < self.last_time \
                and int(t_query / self.h) < self.count - self.capacity:
            raise ValueError(f"delay line: t = {t_query} is older than the history kept "
                             f"(max delay {(self.capacity - 3) * self.h} s)")
        return value
