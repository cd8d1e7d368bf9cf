"""Sinusoids per joint: the reference y_r, the disturbance p(t) and the delays ϑ(t).

All three are offset + amplitude · sin(frequency · t + phase) per joint
(docs/MODEL.md), so one set of compiled functions serves them, with exact
derivatives.  A sinusoid enters them as ``s``, the float64 array
[a1, a2, ω1, ω2, φ1, φ2, o1, o2] (``sinusoid_array``); the classes below hold
one for Python callers.
"""

from __future__ import annotations

import numpy as np

import math

from delayed_arm_sim.core.jit import njit

SINUSOID_SIZE = 8


def sinusoid_array(amplitude, frequency, phase, offset) -> np.ndarray:
    """[a1, a2, ω1, ω2, φ1, φ2, o1, o2] as float64."""
    return np.array([*amplitude, *frequency, *phase, *offset], dtype=np.float64)


def sinusoid_array_of(config) -> np.ndarray:
    """``sinusoid_array`` of a ``params.Config`` of amplitude, frequency, phase, offset."""
    return sinusoid_array(config.amplitude, config.frequency, config.phase, config.offset)


@njit
def sinusoid(s, t):
    """s_i(t) = o_i + a_i sin(ω_i t + φ_i), i = 1, 2."""
    return (s[6] + s[0] * math.sin(s[2] * t + s[4]),
            s[7] + s[1] * math.sin(s[3] * t + s[5]))


@njit
def sinusoid_with_derivatives(s, t):
    """(s1, s2, ṡ1, ṡ2, s̈1, s̈2) at t: ṡ = aω cos(ωt+φ), s̈ = −aω² sin(ωt+φ)."""
    x1, x2 = s[2] * t + s[4], s[3] * t + s[5]
    s1, s2 = math.sin(x1), math.sin(x2)
    c1, c2 = math.cos(x1), math.cos(x2)
    a1w, a2w = s[0] * s[2], s[1] * s[3]
    return (s[6] + s[0] * s1, s[7] + s[1] * s2,
            a1w * c1, a2w * c2,
            -a1w * s[2] * s1, -a2w * s[3] * s2)


@njit
def clamped_sinusoid(s, upper, t):
    """ϑ_i(t) = clamp(o_i + a_i sin(ω_i t + φ_i), 0, ϑ_max): docs/MODEL.md reading 1."""
    v1, v2 = sinusoid(s, t)
    return (0.0 if v1 < 0.0 else upper if v1 > upper else v1,
            0.0 if v2 < 0.0 else upper if v2 > upper else v2)


class Sinusoid:
    """s_i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i), i = 1, 2."""

    def __init__(self, amplitude, frequency, phase, offset):
        self.array = sinusoid_array(amplitude, frequency, phase, offset)

    @classmethod
    def from_config(cls, config) -> "Sinusoid":
        """From a ``params.Config`` of amplitude, frequency, phase, offset."""
        return cls(config.amplitude, config.frequency, config.phase, config.offset)

    def value(self, t: float) -> tuple[float, float]:
        return sinusoid(self.array, t)

    def with_derivatives(self, t: float):
        """(s, ṡ, s̈) at t, each a pair."""
        s1, s2, d1, d2, dd1, dd2 = sinusoid_with_derivatives(self.array, t)
        return (s1, s2), (d1, d2), (dd1, dd2)


class ClampedSinusoid(Sinusoid):
    """ϑ_i(t) = clamp(offset + amplitude sin(frequency t + phase), 0, ϑ_max): reading 1."""

    def __init__(self, amplitude, frequency, phase, offset, upper):
        super().__init__(amplitude, frequency, phase, offset)
        self.upper = float(upper)

    def value(self, t: float) -> tuple[float, float]:
        return clamped_sinusoid(self.array, self.upper, t)
