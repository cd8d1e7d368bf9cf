"""Sinusoids per joint: the reference y_r, the disturbance p(t) and the delays ϑ(t).

All three are offset + amplitude · sin(frequency · t + phase) per joint
(docs/MODEL.md), so one small class serves them, with exact derivatives.
Scalar ``math`` arithmetic: these run every control period.
"""

from __future__ import annotations

import math


class Sinusoid:
    """s_i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i), i = 1, 2."""

    __slots__ = ("a1", "a2", "w1", "w2", "p1", "p2", "o1", "o2")

    def __init__(self, amplitude, frequency, phase, offset):
        self.a1, self.a2 = (float(v) for v in amplitude)
        self.w1, self.w2 = (float(v) for v in frequency)
        self.p1, self.p2 = (float(v) for v in phase)
        self.o1, self.o2 = (float(v) for v in offset)

    @classmethod
    def from_config(cls, c) -> "Sinusoid":
        """From a ``params.Sinusoidal``."""
        return cls(c.amplitude, c.frequency, c.phase, c.offset)

    def value(self, t: float) -> tuple[float, float]:
        return (self.o1 + self.a1 * math.sin(self.w1 * t + self.p1),
                self.o2 + self.a2 * math.sin(self.w2 * t + self.p2))

    def with_derivatives(self, t: float):
        """(s, ṡ, s̈) at t, each a pair: ṡ = aω cos(ωt+φ), s̈ = −aω² sin(ωt+φ)."""
        x1, x2 = self.w1 * t + self.p1, self.w2 * t + self.p2
        s1, s2 = math.sin(x1), math.sin(x2)
        c1, c2 = math.cos(x1), math.cos(x2)
        a1w, a2w = self.a1 * self.w1, self.a2 * self.w2
        return ((self.o1 + self.a1 * s1, self.o2 + self.a2 * s2),
                (a1w * c1, a2w * c2),
                (-a1w * self.w1 * s1, -a2w * self.w2 * s2))


class ClampedSinusoid(Sinusoid):
    """ϑ_i(t) = clamp(offset + amplitude sin(frequency t + phase), 0, ϑ_max): docs/MODEL.md reading 1."""

    __slots__ = ("upper",)

    def __init__(self, amplitude, frequency, phase, offset, upper):
        super().__init__(amplitude, frequency, phase, offset)
        self.upper = float(upper)

    def value(self, t: float) -> tuple[float, float]:
        v1, v2 = Sinusoid.value(self, t)
        hi = self.upper
        return (0.0 if v1 < 0.0 else hi if v1 > hi else v1,
                0.0 if v2 < 0.0 else hi if v2 > hi else v2)
