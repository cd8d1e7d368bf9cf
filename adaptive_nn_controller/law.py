"""The command-filtered adaptive NN backstepping law of the paper, sampled at T_s.

Each signal is one small compiled function (``core.jit.njit``) with its
equation number; ``law_step`` strings them together once per control period.
The controller's own states (s2, r1, r2, Ŵ) advance at the start of each
sample over the actual stamp difference dt, with the inputs held from the
sample before (zero-order hold, docs/MODEL.md "Sampling"): the command filter
exactly, r1, r2 and Ŵ by explicit Euler.  Per-joint signals are pairs of
floats.  The gains are one float64 array ``C`` (``params``) and the
states one float64 array ``S`` (``state``), layouts below: this module is
the law ``adaptive_nn`` of ``core.law_interface`` (its parameters are the
controller's own table's, so ``PARAMETERS`` is empty).
"""

from __future__ import annotations

import math

import numpy as np

from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.law_interface import STEP

PARAMETERS: dict = {}
#: Labels of the diagnostics vector, in the order ``step`` writes them.
DIAGNOSTIC_LABELS = tuple(
    [f"{name}.joint{i}" for name in ("z1", "z1_tilde", "z2_tilde", "r1", "r2", "s2", "s2_dot")
     for i in (1, 2)] + ["W1_norm", "W2_norm", "Y"])

# Layout of C (gains, built once): pairs are [joint 1, joint 2].
K1, K2, K3, ETA, RHO, BETA_GAMMA, BETA_GAMMA_SIGMA, TOLERANCE = 0, 2, 4, 6, 8, 9, 11, 13
FILTER_A, FILTER_OMEGA, FILTER_C, NN_ON, NODES, INV_B2, CENTERS = 14, 15, 16, 17, 18, 19, 20
# Layout of S (states): s2, r1, r2, the previous stamp, what the last sample holds over dt.
S2, R1, R2, T_PREV, HAS_PREV = 0, 2, 4, 6, 7
HELD_T, HELD_S2_0, HELD_R1_DOT, HELD_R2_DOT, HELD_Y, HELD_Z2_TILDE, HELD_HAS_S = \
    8, 9, 11, 13, 15, 16, 18
BASIS = 19                                      # S(Z) of the last sample (l), then Ŵ (2 × l)


@njit
def tracking_error(q, y_r):
    """z1 = x1 − y_r, eq. (5)."""
    return q[0] - y_r[0], q[1] - y_r[1]


@njit
def virtual_control(k1, z1, y_r_dot):
    """s2⁰ = −k1 z1 + ẏ_r, eq. (10)."""
    return -k1[0] * z1[0] + y_r_dot[0], -k1[1] * z1[1] + y_r_dot[1]


@njit
def velocity_error(qdot, s2):
    """z2 = x2 − s2, eq. (5)."""
    return qdot[0] - s2[0], qdot[1] - s2[1]


@njit
def compensated_error(z, r):
    """z̃ = z − r, eq. (6) (z̃1 = z1 − r1, z̃2 = z2 − r2)."""
    return z[0] - r[0], z[1] - r[1]


@njit
def compensating_rates(k1, k2, r1, r2, s2, s2_0):
    """ṙ1 = −k1 r1 + r2 + (s2 − s2⁰), eq. (8); ṙ2 = −k2 r2 − r1, eq. (15)."""
    r1_dot = (-k1[0] * r1[0] + r2[0] + (s2[0] - s2_0[0]),
              -k1[1] * r1[1] + r2[1] + (s2[1] - s2_0[1]))
    r2_dot = (-k2[0] * r2[0] - r1[0], -k2[1] * r2[1] - r1[1])
    return r1_dot, r2_dot


@njit
def singularity_switch(z2_tilde, tolerance=0.0):
    """Y(z̃2) = 0 if |z̃2i| ≤ ε_Y for both joints, else 1, eq. (26)."""
    return 0.0 if abs(z2_tilde[0]) <= tolerance and abs(z2_tilde[1]) <= tolerance else 1.0


@njit
def actual_control(Y, k3, eta, rho, z2_tilde, nn_output):
    """u_i = Y (−k3_i z̃2i − z̃2i/(2η_i) − z̃2i/(4ϱ) − Ŵ_iᵀ S(Z)), eq. (30)/(74)."""
    return (Y * (-(k3[0] + 1.0 / (2.0 * eta[0]) + 1.0 / (4.0 * rho)) * z2_tilde[0]
                 - nn_output[0]),
            Y * (-(k3[1] + 1.0 / (2.0 * eta[1]) + 1.0 / (4.0 * rho)) * z2_tilde[1]
                 - nn_output[1]))


# ---------------------------------------------------------------- command filter, eq. (76)


@njit
def filter_F(a, omega, c, t):
    """F(t) = a e^(−ωt) + c, eq. (76)."""
    return a * math.exp(-omega * t) + c


@njit
def filter_decay(a, omega, c, t, dt):
    """exp(−(Φ(t + dt) − Φ(t))), Φ(t) = ∫ dt / F = (t + ln F(t) / ω) / c, computed
    without cancelling large Φ values."""
    a_e = a * math.exp(-omega * t)
    log_ratio = math.log1p(a_e * math.expm1(-omega * dt) / (a_e + c))
    return math.exp(-(dt + log_ratio / omega) / c)


@njit
def filter_rate(a, omega, c, t, s2, s2_0):
    """ṡ2 = (s2⁰ − s2) / F(t), eq. (76)."""
    F = filter_F(a, omega, c, t)
    return (s2_0[0] - s2[0]) / F, (s2_0[1] - s2[1]) / F


@njit
def filter_advance(a, omega, c, t, dt, s2, s2_0):
    """s2 at t + dt with s2⁰ held over [t, t + dt): exact for F(t) ṡ2 + s2 = s2⁰,
    s2(t + dt) = s2⁰ + (s2(t) − s2⁰) exp(−(Φ(t + dt) − Φ(t)))."""
    e = filter_decay(a, omega, c, t, dt)
    return s2_0[0] + (s2[0] - s2_0[0]) * e, s2_0[1] + (s2[1] - s2_0[1]) * e


# ---------------------------------------------------------------- the RBF network


@njit
def nn_input(q, qdot, s2, s2_dot):
    """Z = [q1, q2, q̇1, q̇2, s21, s22, ṡ21, ṡ22] (docs/MODEL.md reading 7)."""
    return (q[0], q[1], qdot[0], qdot[1], s2[0], s2[1], s2_dot[0], s2_dot[1])


@njit
def rbf_basis(two_c_over_b2, minus_n_c2_over_b2, inv_b2, Z, out):
    """S_j(Z) = exp(−‖Z − c_j·1‖² / b²) into ``out``, c_j = linspace(c_min, c_max, l).

    ‖Z − c_j·1‖² = Σ Z_k² − 2 c_j Σ Z_k + n c_j², so S needs two sums of Z and
    one exp per node: S_j = exp(2 c_j/b² Σ Z − n c_j²/b² − Σ Z² / b²)."""
    sum_z = 0.0
    sum_z2 = 0.0
    for z in Z:
        sum_z += z
        sum_z2 += z * z
    tail = sum_z2 * inv_b2
    for j in range(out.shape[0]):
        out[j] = math.exp((two_c_over_b2[j] * sum_z + minus_n_c2_over_b2[j]) - tail)


def rbf_arrays(nodes: int, center_min: float, center_max: float, width: float, inputs=8):
    """(centres, 2 c_j / b², −n c_j² / b², 1 / b²) of the network (docs/MODEL.md NN)."""
    centers = np.linspace(center_min, center_max, nodes)
    inv_b2 = 1.0 / (width * width)
    return centers, 2.0 * centers * inv_b2, -inputs * centers ** 2 * inv_b2, inv_b2


# ---------------------------------------------------------------- one control period


def params(config) -> np.ndarray:
    """C of the controller's ``params.Config``."""
    nodes = config.nn_nodes
    C = np.zeros(CENTERS + 3 * nodes)
    C[K1:K1 + 2], C[K2:K2 + 2] = config.k1, config.k2
    C[K3:K3 + 2], C[ETA:ETA + 2] = config.k3, config.eta
    C[RHO] = config.rho
    beta, gamma, sigma = config.beta, config.gamma, config.sigma
    bg = (beta * gamma[0], beta * gamma[1])          # β Γ_i = β γ_i I
    C[BETA_GAMMA:BETA_GAMMA + 2] = bg
    C[BETA_GAMMA_SIGMA:BETA_GAMMA_SIGMA + 2] = (bg[0] * sigma[0], bg[1] * sigma[1])
    C[TOLERANCE] = config.singularity_tolerance
    C[FILTER_A], C[FILTER_OMEGA] = config.filter_a, config.filter_omega
    C[FILTER_C] = config.filter_c
    C[NN_ON] = 1.0 if config.nn_enabled else 0.0
    C[NODES] = nodes
    centers, two_c, minus_nc2, inv_b2 = rbf_arrays(
        nodes, config.nn_center_min, config.nn_center_max, config.nn_width)
    C[INV_B2] = inv_b2
    C[CENTERS:CENTERS + nodes] = centers
    C[CENTERS + nodes:CENTERS + 2 * nodes] = two_c
    C[CENTERS + 2 * nodes:CENTERS + 3 * nodes] = minus_nc2
    return C


def state(config) -> np.ndarray:
    """S at the start: s2(0) = r1(0) = r2(0) = 0, Ŵ_i(0) = 0, no sample yet."""
    return np.zeros(BASIS + 3 * config.nn_nodes)


@njit
def law_advance(S, C, dt):
    """States from t_{k−1} to t_k = t_{k−1} + dt with the held inputs of t_{k−1}:
    s2 exactly (eq. 76), r1, r2 (eqs. 8, 15) and Ŵ_i, dŴ_i/dt = Y β Γ_i (z̃2i S(Z)
    − σ_i Ŵ_i) (eq. 32/75), by explicit Euler."""
    s2 = filter_advance(C[FILTER_A], C[FILTER_OMEGA], C[FILTER_C], S[HELD_T], dt,
                        (S[S2], S[S2 + 1]), (S[HELD_S2_0], S[HELD_S2_0 + 1]))
    S[S2], S[S2 + 1] = s2
    for i in range(2):
        S[R1 + i] = S[R1 + i] + dt * S[HELD_R1_DOT + i]
        S[R2 + i] = S[R2 + i] + dt * S[HELD_R2_DOT + i]
    Y = S[HELD_Y]
    if S[HELD_HAS_S] != 0.0 and Y != 0.0:
        nodes = int(C[NODES])
        W = BASIS + nodes
        for i in range(2):
            coef = Y * C[BETA_GAMMA + i] * S[HELD_Z2_TILDE + i]
            leak = Y * C[BETA_GAMMA_SIGMA + i]
            row = W + i * nodes
            for j in range(nodes):
                rate = coef * S[BASIS + j] - leak * S[row + j]
                S[row + j] += rate * dt


@njit(signature=STEP)
def step(S, C, t, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out):
    """u(t_k) and the diagnostics (DIAGNOSTIC_LABELS) of the sample at t_k into
    ``out`` (u1, u2, then the 17 values); ÿ_r is not used by this law."""
    if S[HAS_PREV] != 0.0 and t > S[T_PREV]:
        law_advance(S, C, t - S[T_PREV])
    S[T_PREV] = t
    S[HAS_PREV] = 1.0
    q, qdot = (q1, q2), (v1, v2)
    k1 = (C[K1], C[K1 + 1])
    z1 = tracking_error(q, (y1, y2))
    s2_0 = virtual_control(k1, z1, (yd1, yd2))
    s2 = (S[S2], S[S2 + 1])
    s2_dot = filter_rate(C[FILTER_A], C[FILTER_OMEGA], C[FILTER_C], t, s2, s2_0)
    z2 = velocity_error(qdot, s2)
    r1, r2 = (S[R1], S[R1 + 1]), (S[R2], S[R2 + 1])
    z1_tilde = compensated_error(z1, r1)
    z2_tilde = compensated_error(z2, r2)
    Y = singularity_switch(z2_tilde, C[TOLERANCE])
    nodes = int(C[NODES])
    W = BASIS + nodes
    n1 = n2 = 0.0
    if C[NN_ON] != 0.0:
        basis = S[BASIS:BASIS + nodes]
        rbf_basis(C[CENTERS + nodes:CENTERS + 2 * nodes],
                  C[CENTERS + 2 * nodes:CENTERS + 3 * nodes], C[INV_B2],
                  nn_input(q, qdot, s2, s2_dot), basis)
        for j in range(nodes):                    # Ŵ_iᵀ S(Z), i = 1, 2
            n1 += S[W + j] * basis[j]
            n2 += S[W + nodes + j] * basis[j]
    u1, u2 = actual_control(Y, (C[K3], C[K3 + 1]), (C[ETA], C[ETA + 1]), C[RHO],
                            z2_tilde, (n1, n2))
    r1_dot, r2_dot = compensating_rates(k1, (C[K2], C[K2 + 1]), r1, r2, s2, s2_0)
    S[HELD_T] = t
    S[HELD_S2_0], S[HELD_S2_0 + 1] = s2_0
    S[HELD_R1_DOT], S[HELD_R1_DOT + 1] = r1_dot
    S[HELD_R2_DOT], S[HELD_R2_DOT + 1] = r2_dot
    S[HELD_Y] = Y
    S[HELD_Z2_TILDE], S[HELD_Z2_TILDE + 1] = z2_tilde
    S[HELD_HAS_S] = C[NN_ON]
    w1 = w2 = 0.0
    for j in range(nodes):
        w1 += S[W + j] * S[W + j]
        w2 += S[W + nodes + j] * S[W + nodes + j]
    out[0], out[1] = u1, u2
    out[2], out[3], out[4], out[5], out[6], out[7] = z1 + z1_tilde + z2_tilde
    out[8], out[9], out[10], out[11] = r1 + r2
    out[12], out[13], out[14], out[15] = s2 + s2_dot
    out[16], out[17], out[18] = math.sqrt(w1), math.sqrt(w2), Y
