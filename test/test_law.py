"""The command-filtered adaptive NN law (adaptive_nn_controller.law), equation by equation.

Each function is checked at a chosen state against numbers worked out by hand
with the paper's gains (k1 = 19, k2 = k3 = 37, η = (0.01, 0.02), ϱ = 0.02,
σ = (0.005, 0.001), β = 10, γ = (0.5, 0.3), a = ω = c = 0.001).  The command
filter's exact discretisation is checked against its closed-form step response
evaluated in 40-digit decimal arithmetic, and against a fine RK4 of the ODE.
"""

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adaptive_nn_controller.law import (
    DIAGNOSTIC_LABELS,
    actual_control,
    compensated_error,
    compensating_rates,
    filter_advance,
    filter_F,
    filter_rate,
    nn_input,
    rbf_arrays,
    rbf_basis,
    singularity_switch,
    tracking_error,
    velocity_error,
    virtual_control,
)
from adaptive_nn_controller.law import BASIS
from delayed_arm_sim.core.law_interface import Controller
from delayed_arm_sim.core.params import CONFIGS, node_parameters, parameter_tree

K1, K2, K3 = (19.0, 19.0), (37.0, 37.0), (37.0, 37.0)
ETA, RHO = (0.01, 0.02), 0.02
T_S = 2e-4
approx = lambda x: pytest.approx(x, rel=1e-12, abs=1e-15)   # noqa: E731


def controller(**params):
    tree = parameter_tree({"controller": {"ros__parameters": params}})
    return Controller(CONFIGS["controller"](node_parameters(tree, "controller")))


def W(ctl):
    """Ŵ, row i for joint i (a view of the law's state)."""
    nodes = (len(ctl.state) - BASIS) // 3
    return ctl.state[BASIS + nodes:].reshape(2, nodes)


def diag(diagnostics):
    return dict(zip(DIAGNOSTIC_LABELS, diagnostics))


class CommandFilter:
    """F(t) ṡ2 + s2 = s2⁰, F(t) = a e^(−ωt) + c, eq. (76), through the law's functions."""

    def __init__(self, a: float, omega: float, c: float):
        self.a, self.omega, self.c = float(a), float(omega), float(c)

    def F(self, t: float) -> float:
        return filter_F(self.a, self.omega, self.c, t)

    def rate(self, t: float, s2, s2_0):
        return filter_rate(self.a, self.omega, self.c, t, tuple(s2), tuple(s2_0))

    def advance(self, t: float, dt: float, s2, s2_0):
        return filter_advance(self.a, self.omega, self.c, t, dt, tuple(s2), tuple(s2_0))


class RBFNetwork:
    """S_j(Z) = exp(−‖Z − c_j·1‖² / b²) through the law's ``rbf_arrays``, ``rbf_basis``."""

    def __init__(self, nodes: int, center_min: float, center_max: float, width: float):
        self.centers, *self._arrays = rbf_arrays(nodes, center_min, center_max, width)

    def basis(self, Z) -> np.ndarray:
        out = np.empty(len(self.centers))
        rbf_basis(*self._arrays, tuple(float(z) for z in Z), out)
        return out


# ------------------------------------------------------------------ the signals, by hand


def test_tracking_error_eq5():
    # z1 = q − y_r = (0.1 − 0, −0.2 − 1.5) = (0.1, −1.7)
    assert tracking_error((0.1, -0.2), (0.0, 1.5)) == (0.1, approx(-1.7))


def test_virtual_control_eq10():
    # s2⁰ = −k1 z1 + ẏ_r = (−19 · 0.1 + 1.5, −19 · (−1.7) + 0) = (−1.9 + 1.5, 32.3) = (−0.4, 32.3)
    assert virtual_control(K1, (0.1, -1.7), (1.5, 0.0)) == (approx(-0.4), approx(32.3))
    # gains per joint: k1 = (2, 3): (−2 · 0.1 + 1.5, −3 · (−1.7) + 0) = (1.3, 5.1)
    assert virtual_control((2.0, 3.0), (0.1, -1.7), (1.5, 0.0)) == (approx(1.3), approx(5.1))


def test_velocity_error_eq5():
    # z2 = q̇ − s2 = (0.5 − 0.2, 0.3 − 1.0) = (0.3, −0.7)
    assert velocity_error((0.5, 0.3), (0.2, 1.0)) == (approx(0.3), approx(-0.7))


def test_compensated_errors_eq6():
    # z̃1 = z1 − r1 = (0.1 − 0.02, −1.7 − (−0.05)) = (0.08, −1.65)
    assert compensated_error((0.1, -1.7), (0.02, -0.05)) == (approx(0.08), approx(-1.65))
    # z̃2 = z2 − r2 = (0.3 − 0.01, −0.7 − 0.03) = (0.29, −0.73)
    assert compensated_error((0.3, -0.7), (0.01, 0.03)) == (approx(0.29), approx(-0.73))


def test_compensating_rates_eq8_eq15():
    # r1 = (0.02, −0.05), r2 = (0.01, 0.03), s2 = (0.2, 1.0), s2⁰ = (−0.4, 32.3):
    # ṙ1 = −k1 r1 + r2 + (s2 − s2⁰):
    #   joint 1: −19 · 0.02 + 0.01 + (0.2 + 0.4) = −0.38 + 0.01 + 0.6 = 0.23
    #   joint 2: −19 · (−0.05) + 0.03 + (1.0 − 32.3) = 0.95 + 0.03 − 31.3 = −30.32
    # ṙ2 = −k2 r2 − r1:
    #   joint 1: −37 · 0.01 − 0.02 = −0.39;   joint 2: −37 · 0.03 + 0.05 = −1.06
    r1_dot, r2_dot = compensating_rates(K1, K2, (0.02, -0.05), (0.01, 0.03), (0.2, 1.0),
                                        (-0.4, 32.3))
    assert r1_dot == (approx(0.23), approx(-30.32))
    assert r2_dot == (approx(-0.39), approx(-1.06))


def test_singularity_switch_eq26():
    assert singularity_switch((0.0, 0.0)) == 0.0            # ε_Y = 0: exact zero only
    assert singularity_switch((-0.0, 0.0)) == 0.0
    assert singularity_switch((0.0, 1e-300)) == 1.0
    assert singularity_switch((5e-324, 0.0)) == 1.0
    assert singularity_switch((1e-3, -1e-3), 2e-3) == 0.0   # both inside ε_Y
    assert singularity_switch((2e-3, -2e-3), 2e-3) == 0.0   # |z̃2i| ≤ ε_Y includes the edge
    assert singularity_switch((1e-3, 3e-3), 2e-3) == 1.0    # one outside is enough
    assert singularity_switch((-3e-3, 0.0), 2e-3) == 1.0


def test_actual_control_eq30():
    # gains: k3 + 1/(2η) + 1/(4ϱ) = 37 + 1/0.02 + 1/0.08 = 37 + 50 + 12.5 = 99.5 (joint 1),
    #                               37 + 1/0.04 + 1/0.08 = 37 + 25 + 12.5 = 74.5 (joint 2)
    # z̃2 = (0.5, 0.3), Ŵᵀ S = (0.1, −0.2):
    # u1 = −99.5 · 0.5 − 0.1 = −49.85,  u2 = −74.5 · 0.3 + 0.2 = −22.15
    assert actual_control(1.0, K3, ETA, RHO, (0.5, 0.3), (0.1, -0.2)) == (
        approx(-49.85), approx(-22.15))
    # Y = 0: u = 0 whatever the rest
    assert actual_control(0.0, K3, ETA, RHO, (0.5, 0.3), (0.1, -0.2)) == (0.0, 0.0)


def test_rbf_three_nodes_at_zero():
    # centres (−2, 0, 2), b = 2, Z = 0 ∈ R⁸: ‖Z − c·1‖² = 8 c²
    # S = (e^(−8·4/4), e⁰, e^(−8·4/4)) = (e^−8, 1, e^−8) = (0.00033546262790251185, 1, ...)
    net = RBFNetwork(3, -2.0, 2.0, 2.0)
    np.testing.assert_array_equal(net.centers, [-2.0, 0.0, 2.0])
    S = net.basis((0.0,) * 8)
    np.testing.assert_allclose(S, [0.00033546262790251185, 1.0, 0.00033546262790251185],
                               rtol=1e-13)


def test_rbf_three_nodes_off_centre():
    net = RBFNetwork(3, -2.0, 2.0, 2.0)
    # Z = (1, 0, …, 0): ‖Z − c·1‖² = (1 − c)² + 7 c²:
    #   c = −2: 9 + 28 = 37;  c = 0: 1;  c = 2: 1 + 28 = 29
    np.testing.assert_allclose(net.basis((1.0,) + (0.0,) * 7),
                               [math.exp(-37 / 4), math.exp(-1 / 4), math.exp(-29 / 4)],
                               rtol=1e-13)
    # Z = 1·1: 8 (1 − c)²: c = −2: 72 -> e^−18; c = 0: 8 -> e^−2; c = 2: 8 -> e^−2
    np.testing.assert_allclose(net.basis((1.0,) * 8),
                               [math.exp(-18), math.exp(-2), math.exp(-2)], rtol=1e-13)
    # Z = (0, 0, 0.5, −0.5, 0, 0, 0, 0): Σ Z = 0, Σ Z² = 0.5: 0.5 + 8 c²:
    # c = ±2: 32.5 -> e^−8.125; c = 0: 0.5 -> e^−0.125
    np.testing.assert_allclose(net.basis((0.0, 0.0, 0.5, -0.5, 0.0, 0.0, 0.0, 0.0)),
                               [math.exp(-8.125), math.exp(-0.125), math.exp(-8.125)],
                               rtol=1e-13)


def test_rbf_paper_network_centres():
    # l = 20 centres evenly from −2 to 2: step 4/19
    net = RBFNetwork(20, -2.0, 2.0, 2.0)
    np.testing.assert_allclose(net.centers, [-2.0 + 4.0 * j / 19 for j in range(20)],
                               rtol=0, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-6, 6), min_size=8, max_size=8), st.integers(1, 25),
       st.floats(0.3, 4.0))
def test_rbf_matches_the_definition(Z, nodes, width):
    """S_j = exp(−‖Z − c_j·1‖² / b²) with the squared distance summed directly."""
    net = RBFNetwork(nodes, -2.0, 2.0, width)
    centres = [-2.0] if nodes == 1 else [-2.0 + 4.0 * j / (nodes - 1) for j in range(nodes)]
    direct = [math.exp(-math.fsum((z - c) ** 2 for z in Z) / width ** 2) for c in centres]
    np.testing.assert_allclose(net.basis(Z), direct, rtol=1e-9, atol=1e-300)


def test_nn_input_order():
    # Z = [q1, q2, q̇1, q̇2, s21, s22, ṡ21, ṡ22] (docs/MODEL.md reading 7)
    assert nn_input((1, 2), (3, 4), (5, 6), (7, 8)) == (1, 2, 3, 4, 5, 6, 7, 8)


# ------------------------------------------------------------------ command filter (76)

getcontext().prec = 40
A = OMEGA = C = Decimal("0.001")


def phi(t: Decimal, a=A, omega=OMEGA, c=C) -> Decimal:
    """Φ(t) = ∫ dt/F = (t + ln(a e^(−ωt) + c) / ω) / c, to 40 digits."""
    return (t + (a * (-omega * t).exp() + c).ln() / omega) / c


def closed_form_step(t0, t, s0, a=A, omega=OMEGA, c=C):
    """s2(t) from s2(t0) = 0 under a constant s2⁰: s⁰ (1 − exp(−(Φ(t) − Φ(t0))))."""
    e = (-(phi(Decimal(t), a, omega, c) - phi(Decimal(t0), a, omega, c))).exp()
    return float(Decimal(s0) * (1 - e)), float(-Decimal(s0) * e)


def test_phi_is_the_integral_of_one_over_F():
    # dΦ/dt = 1/F: (Φ(t + e) − Φ(t − e)) / 2e at t = 1 against 1 / (a e^−ω + c)
    t, e = Decimal(1), Decimal("1e-12")
    slope = (phi(t + e) - phi(t - e)) / (2 * e)
    F = A * (-OMEGA * t).exp() + C
    assert abs(slope * F - 1) < Decimal("1e-20")


def test_filter_F_and_rate():
    f = CommandFilter(0.001, 0.001, 0.001)
    # F(0) = a + c = 0.002;
    # ṡ2 = (s2⁰ − s2) / F = ((1 − 0) / 0.002, (−2.5 − 0) / 0.002) = (500, −1250)
    assert f.F(0.0) == approx(0.002)
    assert f.rate(0.0, (0.0, 0.0), (1.0, -2.5)) == (approx(500.0), approx(-1250.0))
    # F(1000) = 0.001 e^−1 + 0.001 = 0.001 · 1.3678794411714423
    assert f.F(1000.0) == approx(0.0013678794411714423)


@pytest.mark.parametrize("t0", [0.0, 500.0])
def test_filter_step_response_is_exact(t0):
    """From s2(t0) = 0 with s2⁰ held, stepped at dt = 0.2 ms: s2 to 1e-12 relative, and
    the part still to go, s2 − s⁰ = −s⁰ e^(−ΔΦ), to 1e-10 while it is above rounding."""
    f = CommandFilter(0.001, 0.001, 0.001)
    s0 = (1.0, -2.5)
    dt = 2e-4
    s2 = (0.0, 0.0)
    checks = {1, 2, 5, 10, 25, 50, 100, 200, 1000}
    for k in range(1, 1001):
        s2 = f.advance(t0 + (k - 1) * dt, dt, s2, s0)
        if k in checks:
            # the steps are dt long exactly (as the float 2e-4 is), so t = t0 + k·dt in decimal
            t = Decimal(t0) + k * Decimal(dt)
            for i in (0, 1):
                value, deviation = closed_form_step(Decimal(t0), t, s0[i])
                assert s2[i] == pytest.approx(value, rel=1e-12), (k, i)
                if abs(deviation) > 1e-6 * abs(s0[i]):
                    assert s2[i] - s0[i] == pytest.approx(deviation, rel=1e-10), (k, i)
    # after 0.2 s (ΔΦ ≈ 100) the filter has converged to s⁰ to rounding
    assert s2 == (approx(s0[0]), approx(s0[1]))


def test_filter_first_step_by_hand():
    """One step from t = 0: ΔΦ = (dt + ln(F(dt)/F(0)) / ω) / c, the decay e^(−ΔΦ)."""
    f = CommandFilter(0.001, 0.001, 0.001)
    value, _ = closed_form_step(0, T_S, 1.0)
    # with F ≈ 0.002 over 0.2 ms: ΔΦ ≈ 0.0002 / 0.002 = 0.1, s2 ≈ 1 − e^−0.1 = 0.0951626
    assert value == pytest.approx(1 - math.exp(-0.1), rel=1e-6)
    assert f.advance(0.0, T_S, (0.0, 0.0), (1.0, 1.0))[0] == pytest.approx(value, rel=1e-14)


def test_filter_constant_F_is_a_plain_exponential():
    """a = 0: F = c, and the decay is exp(−t / c); a tiny ω: F ≈ a + c, exp(−t/(a + c))."""
    plain = CommandFilter(0.0, 1.0, 0.002)
    nearly = CommandFilter(0.001, 1e-12, 0.001)
    s_plain = s_nearly = (0.0, 0.0)
    dt = 2e-4
    for k in range(1, 101):
        s_plain = plain.advance((k - 1) * dt, dt, s_plain, (1.0, 3.0))
        s_nearly = nearly.advance((k - 1) * dt, dt, s_nearly, (1.0, 3.0))
        expected = 1.0 - math.exp(-k * dt / 0.002)
        assert s_plain[0] == pytest.approx(expected, rel=1e-12)
        assert s_plain[1] == pytest.approx(3.0 * expected, rel=1e-12)
        assert s_nearly[0] == pytest.approx(expected, rel=1e-10)


def test_filter_against_a_fine_rk4_of_the_ode():
    """F(t) ṡ2 + s2 = s2⁰ with s2⁰ changing every period (held), RK4 at 1 µs (F ≥ 2 ms)."""
    f = CommandFilter(0.001, 0.001, 0.001)
    dt, sub = 2e-4, 200
    h = dt / sub

    def rhs(t, s, s0):
        return (s0 - s) / (0.001 * math.exp(-0.001 * t) + 0.001)

    s_exact, s_rk = (0.0, 0.0), 0.0
    for k in range(50):
        t = k * dt
        s0 = math.sin(40.0 * t) + 0.5
        s_exact = f.advance(t, dt, s_exact, (s0, s0))
        for j in range(sub):
            tj = t + j * h
            k1 = rhs(tj, s_rk, s0)
            k2 = rhs(tj + h / 2, s_rk + h / 2 * k1, s0)
            k3 = rhs(tj + h / 2, s_rk + h / 2 * k2, s0)
            k4 = rhs(tj + h, s_rk + h * k3, s0)
            s_rk += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        assert s_exact[0] == pytest.approx(s_rk, rel=1e-11, abs=1e-13)


# ------------------------------------------------------------------ the controller, sampled


def test_diagnostics_layout():
    ctl = controller()
    _, d = ctl.step(0.0, (0.1, 0.2), (0.3, 0.4), (0.0, 1.5), (1.5, 0.0))
    assert len(d) == len(DIAGNOSTIC_LABELS) == 17
    assert DIAGNOSTIC_LABELS[-3:] == ("W1_norm", "W2_norm", "Y")


def test_paper_initial_state_has_Y_zero_then_adapts():
    """q = q̇ = 0, y_r(0) = (0, 1.5), ẏ_r(0) = (1.5, 0): z2 = q̇ − s2(0) = 0 and r = 0,
    so z̃2 = 0, Y = 0, u = 0 and dŴ/dt = 0 over the first period."""
    ctl = controller()
    u, d = ctl.step(0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 1.5), (1.5, 0.0))
    d = diag(d)
    assert u == (0.0, 0.0)
    assert d["Y"] == 0.0
    assert (d["z2_tilde.joint1"], d["z2_tilde.joint2"]) == (0.0, 0.0)
    # z1 = (0 − 0, 0 − 1.5) = (0, −1.5)
    assert (d["z1.joint1"], d["z1.joint2"]) == (0.0, -1.5)
    assert not W(ctl).any()

    # second sample at t = T_s, hand-fed q = q̇ = 0 and y_r(T_s) = (1.5 sin T_s, 1.5 cos T_s).
    # Held from t = 0: s2⁰(0) = (−19 · 0 + 1.5, −19 · (−1.5) + 0) = (1.5, 28.5), so
    # s2(T_s) = s2⁰(0) (1 − e^(−ΔΦ)) (exact filter), r1(T_s) = T_s (s2(0) − s2⁰(0))
    # = 2e-4 · (−1.5, −28.5) = (−3e-4, −5.7e-3), r2(T_s) = T_s (−k2 · 0 − 0) = 0,
    # and Ŵ(T_s) = Ŵ(0) + T_s · Y(0) (…) = 0.
    y1 = (1.5 * math.sin(T_S), 1.5 * math.cos(T_S))
    yd1 = (1.5 * math.cos(T_S), -1.5 * math.sin(T_S))
    u, d = ctl.step(T_S, (0.0, 0.0), (0.0, 0.0), y1, yd1)
    d = diag(d)
    assert not W(ctl).any()
    assert (d["W1_norm"], d["W2_norm"]) == (0.0, 0.0)
    s2 = (closed_form_step(0, T_S, 1.5)[0], closed_form_step(0, T_S, 28.5)[0])
    assert (d["s2.joint1"], d["s2.joint2"]) == (approx(s2[0]), approx(s2[1]))
    assert (d["r1.joint1"], d["r1.joint2"]) == (approx(-3e-4), approx(-5.7e-3))
    assert (d["r2.joint1"], d["r2.joint2"]) == (0.0, 0.0)
    # z2 = 0 − s2, z̃2 = z2 − r2 = −s2 ≠ 0: Y = 1, u = (99.5 s21, 74.5 s22) with Ŵ = 0
    assert d["Y"] == 1.0
    z2t = (-s2[0], -s2[1])
    assert (d["z2_tilde.joint1"], d["z2_tilde.joint2"]) == (approx(z2t[0]), approx(z2t[1]))
    assert u == (approx(99.5 * s2[0]), approx(74.5 * s2[1]))

    # third sample: Ŵ_i(2 T_s) = T_s β γ_i z̃2i(T_s) S(Z(T_s)), one Euler step of (32)
    # (the σ term is σ Ŵ(T_s) = 0).  Z(T_s) = (0, 0, 0, 0, s2, ṡ2) with
    # ṡ2 = (s2⁰(T_s) − s2) / F(T_s), s2⁰(T_s) = −19 (q − y_r(T_s)) + ẏ_r(T_s).
    s2_0 = (19.0 * y1[0] + yd1[0], 19.0 * y1[1] + yd1[1])
    F = 0.001 * math.exp(-0.001 * T_S) + 0.001
    Z = np.array([0, 0, 0, 0, s2[0], s2[1], (s2_0[0] - s2[0]) / F, (s2_0[1] - s2[1]) / F])
    centres = np.array([-2.0 + 4.0 * j / 19 for j in range(20)])
    S = np.exp(-((Z[None, :] - centres[:, None]) ** 2).sum(axis=1) / 4.0)
    ctl.step(2 * T_S, (0.0, 0.0), (0.0, 0.0), y1, yd1)
    np.testing.assert_allclose(W(ctl)[0], T_S * 10 * 0.5 * z2t[0] * S, rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(W(ctl)[1], T_S * 10 * 0.3 * z2t[1] * S, rtol=1e-9, atol=1e-300)


def test_ydot_r_paper_at_zero_is_not_exactly_zero_but_z2_is():
    # ẏ_r2(0) = 1.5 cos(π/2) = 9.2e-17 in floating point: the switch must not depend on it
    ctl = controller()
    u, d = ctl.step(0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 1.5), (1.5, 1.5 * math.cos(math.pi / 2)))
    assert u == (0.0, 0.0) and diag(d)["Y"] == 0.0


def small_network_controller(**params):
    return controller(nn={"nodes": 3, "center_min": -2.0, "center_max": 2.0, "width": 2.0},
                      **params)


S3 = np.array([math.exp(-8.125), math.exp(-0.125), math.exp(-8.125)])


def test_adaptation_eq32_two_euler_steps_by_hand():
    """3 nodes, y_r = ẏ_r = 0, q = 0, q̇ = (0.5, −0.5) at every sample.

    z1 = 0, s2⁰ = 0, so s2, ṡ2, r1, r2 stay 0; z̃2 = q̇ = (0.5, −0.5), Y = 1;
    Z = (0, 0, 0.5, −0.5, 0, 0, 0, 0): S = (e^−8.125, e^−0.125, e^−8.125) (see above).
    β Γ_1 = 10 · 0.5 = 5, β Γ_2 = 10 · 0.3 = 3.
    """
    ctl = small_network_controller()
    state = ((0.0, 0.0), (0.5, -0.5), (0.0, 0.0), (0.0, 0.0))
    # t = 0, Ŵ = 0:  u = (−99.5 · 0.5, −74.5 · (−0.5)) = (−49.75, 37.25)
    u, _ = ctl.step(0.0, *state)
    assert u == (approx(-49.75), approx(37.25))
    # t = T_s:  Ŵ1 = T_s · 5 · (0.5 S − 0.005 · 0) = 2e-4 · 2.5 S = 5e-4 S
    #           Ŵ2 = T_s · 3 · (−0.5 S − 0.001 · 0) = −3e-4 S
    u, d = ctl.step(T_S, *state)
    np.testing.assert_allclose(W(ctl)[0], 5e-4 * S3, rtol=1e-13)
    np.testing.assert_allclose(W(ctl)[1], -3e-4 * S3, rtol=1e-13)
    # u = −gain z̃2 − Ŵᵀ S:  u1 = −49.75 − 5e-4 ‖S‖²,  u2 = 37.25 + 3e-4 ‖S‖²
    SS = float(S3 @ S3)
    assert u == (approx(-49.75 - 5e-4 * SS), approx(37.25 + 3e-4 * SS))
    assert diag(d)["W1_norm"] == approx(5e-4 * math.sqrt(SS))
    # t = 2 T_s: the leakage enters:  Ŵ1 = 5e-4 S + T_s · 5 · (0.5 S − 0.005 · 5e-4 S)
    #   = 5e-4 S (1 − 5 · 0.005 · 2e-4) + 5e-4 S = 5e-4 S (2 − 5e-6)
    #           Ŵ2 = −3e-4 S (1 − 3 · 0.001 · 2e-4) − 3e-4 S = −3e-4 S (2 − 6e-7)
    ctl.step(2 * T_S, *state)
    np.testing.assert_allclose(W(ctl)[0], 5e-4 * (2 - 5e-6) * S3, rtol=1e-13)
    np.testing.assert_allclose(W(ctl)[1], -3e-4 * (2 - 6e-7) * S3, rtol=1e-13)


def test_states_advance_over_the_actual_stamp_difference():
    """A sample 3 T_s after the one before: r1 moves by 3 T_s · ṙ1, not T_s · ṙ1."""
    ctl = controller()
    ctl.step(0.0, (0.0, 0.0), (0.0, 0.0), (0.0, 1.5), (1.5, 0.0))
    _, d = ctl.step(3 * T_S, (0.0, 0.0), (0.0, 0.0), (0.0, 1.5), (1.5, 0.0))
    d = diag(d)
    # ṙ1(0) = s2(0) − s2⁰(0) = (−1.5, −28.5): r1 = 6e-4 · (−1.5, −28.5) = (−9e-4, −0.0171)
    assert (d["r1.joint1"], d["r1.joint2"]) == (approx(-9e-4), approx(-0.0171))
    s2 = closed_form_step(0, 3 * T_S, 28.5)[0]
    assert d["s2.joint2"] == approx(s2)


def test_sample_times_must_increase():
    ctl = controller()
    ctl.step(0.001, (0.0, 0.0), (0.0, 0.0), (0.0, 1.5), (1.5, 0.0))
    for t in (0.001, 0.0005):
        with pytest.raises(ValueError):
            ctl.step(t, (0.0, 0.0), (0.0, 0.0), (0.0, 1.5), (1.5, 0.0))


def test_singularity_tolerance_freezes_small_errors():
    # ε_Y = 0.6: z̃2 = (0.5, −0.5) is inside, so Y = 0, u = 0 and Ŵ stays 0
    ctl = small_network_controller(singularity_tolerance=0.6)
    state = ((0.0, 0.0), (0.5, -0.5), (0.0, 0.0), (0.0, 0.0))
    for k in range(3):
        u, d = ctl.step(k * T_S, *state)
        assert u == (0.0, 0.0) and diag(d)["Y"] == 0.0
    assert not W(ctl).any()


def test_without_the_network_u_has_no_nn_term():
    """nn.enabled false: u = −(k3 + 1/(2η) + 1/(4ϱ)) z̃2 exactly, Ŵ stays zero."""
    ctl = controller(nn={"enabled": False})
    # first sample, s2 = r = 0: z̃2 = q̇ = (0.4, −0.2):
    # u = (−99.5 · 0.4, −74.5 · (−0.2)) = (−39.8, 14.9)
    u, _ = ctl.step(0.0, (0.1, 1.2), (0.4, -0.2), (0.0, 1.5), (1.5, 0.0))
    assert u == (approx(-39.8), approx(14.9))
    for k in range(1, 200):
        t = k * T_S
        q = (0.1 + 0.3 * t, 1.2 - 0.1 * t)
        u, d = ctl.step(t, q, (0.4, -0.2), (1.5 * math.sin(t), 1.5 * math.cos(t)),
                        (1.5 * math.cos(t), -1.5 * math.sin(t)))
        d = diag(d)
        assert d["Y"] == 1.0
        assert u == (approx(-99.5 * d["z2_tilde.joint1"]), approx(-74.5 * d["z2_tilde.joint2"]))
        assert (d["W1_norm"], d["W2_norm"]) == (0.0, 0.0)
    assert not W(ctl).any()


def test_diagnostics_on_every_n_th_sample_from_the_first():
    """diagnostics_every = 4: samples 0, 4, 8 of 0..9 carry them, 3 in all."""
    from delayed_arm_sim.core.law_interface import carries_diagnostics, diagnostics_count

    assert [k for k in range(10) if carries_diagnostics(k, 4)] == [0, 4, 8]
    assert [diagnostics_count(n, 4) for n in (0, 1, 4, 5, 9, 10)] == [0, 1, 1, 2, 3, 3]
    assert [k for k in range(3) if carries_diagnostics(k, 1)] == [0, 1, 2]
