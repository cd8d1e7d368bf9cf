"""The command-filtered adaptive NN backstepping law of the paper, sampled at T_s.

Each signal is one small function with its equation number; ``AdaptiveNNController``
strings them together once per control period.  The controller's own states
(s2, r1, r2, Ŵ) advance at the start of each sample over the actual stamp
difference dt, with the inputs held from the sample before (zero-order hold,
docs/MODEL.md "Sampling"): the command filter exactly, r1, r2 and Ŵ by explicit
Euler.  Per-joint signals are pairs of floats; the network is numpy.
"""

from __future__ import annotations

import math

import numpy as np

#: Labels of the diagnostics vector, in the order ``step`` returns them.
DIAGNOSTIC_LABELS = tuple(
    [f"{name}.joint{i}" for name in ("z1", "z1_tilde", "z2_tilde", "r1", "r2", "s2", "s2_dot")
     for i in (1, 2)] + ["W1_norm", "W2_norm", "Y"])


def tracking_error(q, y_r):
    """z1 = x1 − y_r, eq. (5)."""
    return q[0] - y_r[0], q[1] - y_r[1]


def virtual_control(k1, z1, y_r_dot):
    """s2⁰ = −k1 z1 + ẏ_r, eq. (10)."""
    return -k1[0] * z1[0] + y_r_dot[0], -k1[1] * z1[1] + y_r_dot[1]


def velocity_error(qdot, s2):
    """z2 = x2 − s2, eq. (5)."""
    return qdot[0] - s2[0], qdot[1] - s2[1]


def compensated_error(z, r):
    """z̃ = z − r, eq. (6) (z̃1 = z1 − r1, z̃2 = z2 − r2)."""
    return z[0] - r[0], z[1] - r[1]


def compensating_rates(k1, k2, r1, r2, s2, s2_0):
    """ṙ1 = −k1 r1 + r2 + (s2 − s2⁰), eq. (8); ṙ2 = −k2 r2 − r1, eq. (15)."""
    r1_dot = tuple(-k1[i] * r1[i] + r2[i] + (s2[i] - s2_0[i]) for i in (0, 1))
    r2_dot = tuple(-k2[i] * r2[i] - r1[i] for i in (0, 1))
    return r1_dot, r2_dot


def singularity_switch(z2_tilde, tolerance=0.0) -> float:
    """Y(z̃2) = 0 if |z̃2i| ≤ ε_Y for both joints, else 1, eq. (26)."""
    return 0.0 if abs(z2_tilde[0]) <= tolerance and abs(z2_tilde[1]) <= tolerance else 1.0


def actual_control(Y, k3, eta, rho, z2_tilde, nn_output):
    """u_i = Y (−k3_i z̃2i − z̃2i/(2η_i) − z̃2i/(4ϱ) − Ŵ_iᵀ S(Z)), eq. (30)/(74)."""
    return tuple(Y * (-(k3[i] + 1.0 / (2.0 * eta[i]) + 1.0 / (4.0 * rho)) * z2_tilde[i]
                      - nn_output[i]) for i in (0, 1))


class CommandFilter:
    """F(t) ṡ2 + s2 = s2⁰, F(t) = a e^(−ωt) + c, eq. (76), exact for a held s2⁰.

    With Φ(t) = ∫ dt / F = (t + ln F(t) / ω) / c, the held-input solution is
    s2(t + dt) = s2⁰ + (s2(t) − s2⁰) exp(−(Φ(t + dt) − Φ(t))).
    """

    def __init__(self, a: float, omega: float, c: float):
        self.a, self.omega, self.c = a, omega, c

    def F(self, t: float) -> float:
        return self.a * math.exp(-self.omega * t) + self.c

    def decay(self, t: float, dt: float) -> float:
        """exp(−(Φ(t + dt) − Φ(t))), computed without cancelling large Φ values."""
        a_e = self.a * math.exp(-self.omega * t)
        log_ratio = math.log1p(a_e * math.expm1(-self.omega * dt) / (a_e + self.c))
        return math.exp(-(dt + log_ratio / self.omega) / self.c)

    def rate(self, t: float, s2, s2_0):
        """ṡ2 = (s2⁰ − s2) / F(t), eq. (76)."""
        F = self.F(t)
        return (s2_0[0] - s2[0]) / F, (s2_0[1] - s2[1]) / F

    def advance(self, t: float, dt: float, s2, s2_0):
        """s2 at t + dt with s2⁰ held over [t, t + dt)."""
        e = self.decay(t, dt)
        return s2_0[0] + (s2[0] - s2_0[0]) * e, s2_0[1] + (s2[1] - s2_0[1]) * e


class RBFNetwork:
    """S_j(Z) = exp(−‖Z − c_j·1‖² / b²), c_j = linspace(c_min, c_max, l) (docs/MODEL.md NN).

    ‖Z − c_j·1‖² = Σ Z_k² − 2 c_j Σ Z_k + n c_j², so S needs two sums of Z and
    one exp over the l nodes.
    """

    def __init__(self, nodes: int, center_min: float, center_max: float, width: float,
                 inputs: int = 8):
        self.centers = np.linspace(center_min, center_max, nodes)
        self.inputs = inputs
        self._inv_b2 = 1.0 / (width * width)
        self._two_c_over_b2 = 2.0 * self.centers * self._inv_b2
        self._minus_n_c2_over_b2 = -inputs * self.centers ** 2 * self._inv_b2
        self._buffer = np.empty(nodes)

    def basis(self, Z) -> np.ndarray:
        """S(Z) for the 8-component input Z; a fresh array (the caller keeps it)."""
        sum_z = math.fsum(Z)
        sum_z2 = math.fsum(z * z for z in Z)
        S = self._two_c_over_b2 * sum_z
        S += self._minus_n_c2_over_b2
        S -= sum_z2 * self._inv_b2
        return np.exp(S, out=S)


def nn_input(q, qdot, s2, s2_dot):
    """Z = [q1, q2, q̇1, q̇2, s21, s22, ṡ21, ṡ22] (docs/MODEL.md reading 7)."""
    return (q[0], q[1], qdot[0], qdot[1], s2[0], s2[1], s2_dot[0], s2_dot[1])


class AdaptiveNNController:
    """u_k from (t_k, q, q̇, y_r, ẏ_r): eqs. (5)–(32), sampled."""

    def __init__(self, config):
        c = config
        self.config = c
        self.k1, self.k2, self.k3 = c.k1, c.k2, c.k3
        self.eta, self.rho, self.sigma = c.eta, c.rho, c.sigma
        self.beta_gamma = (c.beta * c.gamma[0], c.beta * c.gamma[1])  # β Γ_i = β γ_i I
        self._beta_gamma_sigma = np.array([[self.beta_gamma[0] * c.sigma[0]],
                                           [self.beta_gamma[1] * c.sigma[1]]])
        self.tolerance = c.singularity_tolerance
        self.filter = CommandFilter(c.filter_a, c.filter_omega, c.filter_c)
        self.network = (RBFNetwork(c.nn_nodes, c.nn_center_min, c.nn_center_max, c.nn_width)
                        if c.nn_enabled else None)
        self.reset()

    def reset(self):
        self.s2 = (0.0, 0.0)          # s2(0) = 0
        self.r1 = (0.0, 0.0)          # r1(0) = 0
        self.r2 = (0.0, 0.0)          # r2(0) = 0
        nodes = self.config.nn_nodes
        self.W = np.zeros((2, nodes))  # Ŵ_i(0) = 0, row i
        self.t_prev = None
        self._held = None             # what the sample before holds over dt

    # -- one control period -------------------------------------------------

    def advance(self, dt: float):
        """States from t_{k−1} to t_k = t_{k−1} + dt with the held inputs of t_{k−1}."""
        t, s2_0, r1_dot, r2_dot, Y, z2_tilde, S = self._held
        self.s2 = self.filter.advance(t, dt, self.s2, s2_0)
        self.r1 = (self.r1[0] + dt * r1_dot[0], self.r1[1] + dt * r1_dot[1])
        self.r2 = (self.r2[0] + dt * r2_dot[0], self.r2[1] + dt * r2_dot[1])
        if S is not None and Y:
            rate = self.adaptation_rate(Y, z2_tilde, S)
            rate *= dt
            self.W += rate

    def adaptation_rate(self, Y, z2_tilde, S):
        """dŴ_i/dt = Y β Γ_i (z̃2i S(Z) − σ_i Ŵ_i), eq. (32)/(75); rows i = 1, 2."""
        bg = self.beta_gamma
        rate = np.outer((Y * bg[0] * z2_tilde[0], Y * bg[1] * z2_tilde[1]), S)
        rate -= (Y * self._beta_gamma_sigma) * self.W
        return rate

    def step(self, t: float, q, qdot, y_r, y_r_dot, diagnostics: bool = True):
        """u(t_k) and the diagnostics (DIAGNOSTIC_LABELS, or None if not wanted)
        for the sample at t_k."""
        if self.t_prev is not None:
            dt = t - self.t_prev
            if not dt > 0:
                raise ValueError(f"sample time {t} does not follow {self.t_prev}")
            self.advance(dt)
        self.t_prev = t
        z1 = tracking_error(q, y_r)
        s2_0 = virtual_control(self.k1, z1, y_r_dot)
        s2 = self.s2
        s2_dot = self.filter.rate(t, s2, s2_0)
        z2 = velocity_error(qdot, s2)
        z1_tilde = compensated_error(z1, self.r1)
        z2_tilde = compensated_error(z2, self.r2)
        Y = singularity_switch(z2_tilde, self.tolerance)
        if self.network is not None:
            S = self.network.basis(nn_input(q, qdot, s2, s2_dot))
            nn_output = self.W @ S                       # Ŵ_iᵀ S(Z), i = 1, 2
        else:
            S, nn_output = None, (0.0, 0.0)
        u = actual_control(Y, self.k3, self.eta, self.rho, z2_tilde, nn_output)
        r1_dot, r2_dot = compensating_rates(self.k1, self.k2, self.r1, self.r2, s2, s2_0)
        self._held = (t, s2_0, r1_dot, r2_dot, Y, z2_tilde, S)
        u = (float(u[0]), float(u[1]))
        if not diagnostics:
            return u, None
        W = self.W
        return u, (*z1, *z1_tilde, *z2_tilde, *self.r1, *self.r2, *s2, *s2_dot,
                   math.sqrt(W[0] @ W[0]), math.sqrt(W[1] @ W[1]), Y)
