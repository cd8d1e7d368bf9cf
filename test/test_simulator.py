"""PlantSimulator: RK4 with the input held over each control period (docs/MODEL.md "Sampling").

What is checked, each against something the simulator does not compute itself:
an exact solution (constant joint-1 acceleration at q2 = 0), the observed order
of convergence, an independent transcription of eq. (67), conservation of
kinetic energy (docs/MODEL.md Notation 1: Ṁ − 2C skew-symmetric), the delayed
positions read from the recorded trajectory, the held/clamped effort, the
divergence guard, and the integer-nanosecond clock.
"""

import math

import pytest

from delayed_arm_sim.core.dynamics import gravity_vector
from delayed_arm_sim.core.params import node_parameters, parameter_tree, CONFIGS
from delayed_arm_sim.core.simulator import DivergenceError, PlantSimulator
from dynamics_helpers import kinetic_energy

NO_DISTURBANCE = {"amplitude": [0.0, 0.0], "offset": [0.0, 0.0]}


def plant(control_period=None, **params):
    """A PlantSimulator on the defaults (the paper's plant) with some parameters changed."""
    overrides = {"plant": {"ros__parameters": params}}
    if control_period is not None:
        overrides["/**"] = {"ros__parameters": {"control_period": control_period}}
    return PlantSimulator(CONFIGS["plant"](node_parameters(parameter_tree(overrides), "plant")))


# ------------------------------------------------------------------ exact solution


@pytest.mark.parametrize("substeps", [1, 3])
def test_zero_order_hold_exact_piecewise_constant_acceleration(substeps):
    """Gravity 0, no T, no p, q2 = q̇2 = 0: then sin q2 = 0, C = 0, M = M(0) constant, and
    u = M(0) (α, 0) = (0.29758 α, 0.07802 α) gives q̈ = (α, 0) exactly (test_dynamics
    checks M(0)).  With α_k changing every period the exact solution is piecewise
    quadratic; RK4 reproduces it only if u_k is held over the whole period."""
    T_s = 1e-3
    sim = plant(T_s, gravity=0.0, delay_term="none", disturbance=NO_DISTURBANCE,
                initial_position=[0.2, 0.0], initial_velocity=[0.5, 0.0], substeps=substeps)
    q1, v1 = 0.2, 0.5
    for k in range(400):
        alpha = 10.0 * math.sin(0.05 * k) + (3.0 if k % 2 else -3.0)
        state = sim.step(0.29758 * alpha, 0.07802 * alpha)
        q1 += v1 * T_s + 0.5 * alpha * T_s * T_s
        v1 += alpha * T_s
        assert sim.effort == (0.29758 * alpha, 0.07802 * alpha)
        assert state[0] == pytest.approx(q1, abs=1e-12)
        assert state[2] == pytest.approx(v1, abs=1e-12)
        assert abs(state[1]) < 1e-12 and abs(state[3]) < 1e-12


# ------------------------------------------------------------------ order of convergence


def _end_state(substeps, **params):
    sim = plant(0.01, substeps=substeps, initial_velocity=[1.0, -1.0], **params)
    for _ in range(100):                       # 1 s, u held at (1, −0.5)
        sim.step(1.0, -0.5)
    return sim.state


def _errors(levels, reference, **params):
    ref = _end_state(reference, **params)
    return [max(abs(a - b) for a, b in zip(_end_state(n, **params), ref)) for n in levels]


def test_rk4_is_fourth_order_without_the_delay_term():
    """Halving h divides the error at t = 1 s by ~2⁴ = 16 (gravity and p(t) on)."""
    e = _errors((4, 8, 16), 256, delay_term="none")     # h = 2.5, 1.25, 0.625 ms
    assert e[0] > 1e-9                   # above rounding, so the ratios mean something
    for coarse, fine in zip(e, e[1:]):
        assert 12.0 < coarse / fine < 20.0, e


def test_delay_term_limits_the_order_to_two():
    """With T(q_d) on, the linearly interpolated history (error O(h²)) sets the order: ~2² = 4."""
    e = _errors((8, 16, 32), 256)
    for coarse, fine in zip(e, e[1:]):
        assert 3.0 < coarse / fine < 6.0, e


def test_matches_an_independent_transcription_of_eq67():
    """docs/MODEL.md's plant typed out again here, integrated by the same textbook RK4 with u held."""
    mb, La, Lb, Lcb, g = 0.7, 0.36, 0.32, 0.16, 9.81
    ma_Lca = 1.0 * 0.18

    def f(t, x, u):
        q1, q2, v1, v2 = x
        c2, s2 = math.cos(q2), math.sin(q2)
        M11 = mb * (La ** 2 + Lcb ** 2 + 2 * La * Lcb * c2) + 1.0 * 0.18 ** 2 + 0.05612 + 0.01978
        M12 = mb * (Lcb ** 2 + La * Lcb * c2) + 0.01978
        M22 = mb * Lcb ** 2 + 0.01978
        h = mb * La * Lcb * s2
        Cq1 = -h * v2 * v1 - h * (v1 + v2) * v2
        Cq2 = h * v1 * v1
        G1 = (ma_Lca + mb * La) * g * math.cos(q1) + mb * Lcb * g * math.cos(q1 + q2)
        G2 = mb * Lcb * g * math.cos(q1 + q2)
        J11 = -La * math.sin(q1) - Lb * math.sin(q1 + q2)
        J12 = -Lb * math.sin(q1 + q2)
        J21 = La * math.cos(q1) + Lb * math.cos(q1 + q2)
        J22 = Lb * math.cos(q1 + q2)
        p1 = 1.5 + 0.5 * math.sin(t)
        p2 = 0.5 + 1.5 * math.sin(t + math.pi / 2)
        b1 = u[0] - Cq1 - G1 - (J11 * p1 + J21 * p2)
        b2 = u[1] - Cq2 - G2 - (J12 * p1 + J22 * p2)
        det = M11 * M22 - M12 * M12
        return (v1, v2, (M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det)

    T_s = 1e-3
    sim = plant(T_s, delay_term="none", initial_position=[0.3, -0.4],
                initial_velocity=[0.5, 1.0])
    x, t = (0.3, -0.4, 0.5, 1.0), 0.0
    for k in range(1000):
        u = (2.0 * math.cos(0.01 * k), -1.0)
        sim.step(*u)
        k1 = f(t, x, u)
        k2 = f(t + T_s / 2, tuple(a + T_s / 2 * b for a, b in zip(x, k1)), u)
        k3 = f(t + T_s / 2, tuple(a + T_s / 2 * b for a, b in zip(x, k2)), u)
        k4 = f(t + T_s, tuple(a + T_s * b for a, b in zip(x, k3)), u)
        x = tuple(a + T_s / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                  for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
        t = (k + 1) * T_s
    assert abs(x[0]) + abs(x[2]) > 0.1                     # it went somewhere
    for mine, theirs in zip(x, sim.state):
        assert mine == pytest.approx(theirs, abs=1e-9)


# ------------------------------------------------------------------ energy


def _max_kinetic_energy_drift(T_s, duration, gravity, torque):
    """Max |K(t) − K(0)| / K(0) with T off, p = 0, from q = (0.3, 0.5), q̇ = (1, −2)."""
    sim = plant(T_s, gravity=gravity, delay_term="none", disturbance=NO_DISTURBANCE,
                initial_position=[0.3, 0.5], initial_velocity=[1.0, -2.0])
    arm = sim.model.arm
    K0 = kinetic_energy(arm, (0.3, 0.5), (1.0, -2.0))
    drift = 0.0
    for _ in range(round(duration / T_s)):
        sim.step(*torque(arm, T_s, *sim.state))
        q1, q2, v1, v2 = sim.state
        drift = max(drift, abs(kinetic_energy(arm, (q1, q2), (v1, v2)) - K0) / K0)
    return drift, sim


def _no_torque(arm, T_s, q1, q2, v1, v2):
    return 0.0, 0.0


def _gravity_at_start(arm, T_s, q1, q2, v1, v2):
    return gravity_vector(arm.constants, q1, q2)


def _gravity_at_predicted_midpoint(arm, T_s, q1, q2, v1, v2):
    return gravity_vector(arm.constants, q1 + 0.5 * T_s * v1, q2 + 0.5 * T_s * v2)


def test_kinetic_energy_conserved_without_gravity():
    """g = 0, u = 0: M q̈ + C q̇ = 0, so dK/dt = ½ q̇ᵀ(Ṁ − 2C) q̇ = 0 exactly.
    Tolerance 1e-12 relative over 10 s at T_s = 1 ms (RK4 error ~h⁴; measured ~6e-14)."""
    drift, _ = _max_kinetic_energy_drift(1e-3, 10.0, 0.0, _no_torque)
    assert drift < 1e-12


@pytest.fixture(scope="module")
def gravity_compensated_run():
    """u_k = G(q(t_k)) held over [t_k, t_k + T_s), 10 s at T_s = 0.2 ms."""
    return _max_kinetic_energy_drift(2e-4, 10.0, 9.81, _gravity_at_start)


def test_kinetic_energy_conserved_with_gravity_compensation(gravity_compensated_run):
    """u = G(q) cancels gravity only at t_k; over the period G(q(t)) − G(q(t_k)) = O(T_s),
    a first-order error in the work done.  Tolerance 2 % at T_s = 0.2 ms (measured 1.1 %);
    K(0) = 0.0731 J, so that is 1.5 mJ over 10 s of the arm spinning."""
    drift, _ = gravity_compensated_run
    assert drift < 0.02


def test_gravity_compensation_drift_is_the_hold_error(gravity_compensated_run):
    """The drift above is the hold, not the model: it halves with T_s (first order) ..."""
    drift_02, _ = gravity_compensated_run
    drift_04, _ = _max_kinetic_energy_drift(4e-4, 10.0, 9.81, _gravity_at_start)
    assert 1.6 < drift_04 / drift_02 < 2.5
    # ... and G taken at the predicted midpoint q_k + (T_s/2) q̇_k, second order in T_s,
    # leaves 4e-6 at 1 ms (measured 4.3e-6), a quarter of that at 0.5 ms.
    drift_1ms, _ = _max_kinetic_energy_drift(1e-3, 10.0, 9.81, _gravity_at_predicted_midpoint)
    assert drift_1ms < 1e-5
    drift_05ms, _ = _max_kinetic_energy_drift(5e-4, 10.0, 9.81, _gravity_at_predicted_midpoint)
    assert 3.0 < drift_1ms / drift_05ms < 5.5


def test_time_is_k_times_the_period_in_integer_nanoseconds(gravity_compensated_run):
    """After 50 000 steps of 200 000 ns: exactly 10 000 000 000 ns."""
    _, sim = gravity_compensated_run
    assert sim.k == 50_000
    assert sim.t_ns == 10_000_000_000
    assert isinstance(sim.t_ns, int)
    assert abs(sim.t - 10.0) <= 2 * math.ulp(10.0)
    # a float sum of T_s would have drifted: the clock does not accumulate
    naive = 0.0
    for _ in range(50_000):
        naive += 2e-4
    assert naive != 10.0


# ------------------------------------------------------------------ delayed positions


def test_delayed_positions_come_from_the_simulated_past():
    """Constant ϑ = (0.1 s, clamped 0.25 -> ϑ_max = 0.2 s) at T_s = 1 ms: q_d(t_k) is the
    recorded q(t_k − ϑ), and q(0) while t_k < ϑ."""
    T_s = 1e-3
    sim = plant(T_s, initial_position=[0.1, -0.2],
                delay={"amplitude": [0.0, 0.0], "offset": [0.1, 0.25], "max": 0.2})
    positions = [(0.1, -0.2)]
    for k in range(600):
        sim.step(0.5 * math.sin(0.01 * k), 0.0)
        positions.append(sim.state[:2])
        t = sim.t
        qd1, qd2 = sim.model.delayed_positions(t, sim.state[0], sim.state[1], sim.history)
        n = k + 1
        assert qd1 == pytest.approx(positions[n - 100][0] if n >= 100 else 0.1, abs=1e-12)
        assert qd2 == pytest.approx(positions[n - 200][1] if n >= 200 else -0.2, abs=1e-12)


# ------------------------------------------------------------------ held and clamped effort


def test_effort_is_the_held_command_without_limit():
    sim = plant()
    for u in ((3.0, -4.0), (-120.5, 0.25), (0.0, 0.0)):
        sim.step(*u)
        assert sim.effort == u


def test_effort_limit_clamps_each_joint():
    """effort_limit [2, 0]: |u1| ≤ 2, joint 2 unlimited (0 means no limit)."""
    sim = plant(effort_limit=[2.0, 0.0])
    sim.step(5.0, -7.0)
    assert sim.effort == (2.0, -7.0)
    sim.step(-5.0, 1e3)
    assert sim.effort == (-2.0, 1e3)
    sim.step(1.5, 0.0)
    assert sim.effort == (1.5, 0.0)


def test_the_clamped_torque_is_what_acts():
    clamped = plant(effort_limit=[2.0, 1.0])
    free = plant()
    for _ in range(10):
        clamped.step(5.0, -7.0)
        free.step(2.0, -1.0)
    assert clamped.state == free.state


# ------------------------------------------------------------------ divergence guard


def _one_line_naming(exc, *words):
    text = str(exc)
    assert "\n" not in text
    for word in words:
        assert word in text, (word, text)


def test_huge_torque_trips_the_speed_guard():
    sim = plant()                              # T_s = 0.2 ms, max_speed 500 rad/s
    with pytest.raises(DivergenceError) as exc:
        sim.step(1e6, 0.0)
    _one_line_naming(exc.value, "t = 0.0002", "max_speed", "500")


def test_speed_guard_uses_the_parameter():
    sim = plant(max_speed=5.0)
    with pytest.raises(DivergenceError) as exc:
        for _ in range(1000):
            sim.step(50.0, 0.0)
    _one_line_naming(exc.value, "t = ", "max_speed 5.0")
    assert sim.k < 1000


def test_overflowing_torque_trips_the_non_finite_guard():
    sim = plant()
    with pytest.raises(DivergenceError) as exc:
        sim.step(1e200, 0.0)
    _one_line_naming(exc.value, "t = 0.0002", "non-finite")


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_command_raises_divergence_error(bad):
    sim = plant()
    with pytest.raises(DivergenceError) as exc:
        sim.step(bad, 0.0)
    _one_line_naming(exc.value, "t = ")


def test_nan_command_with_effort_limit_is_not_applied():
    sim = plant(effort_limit=[10.0, 10.0])
    with pytest.raises(DivergenceError):
        sim.step(math.nan, 0.0)


def test_divergence_inside_a_stage_raises_divergence_error():
    sim = plant(max_speed=1e300)
    with pytest.raises(DivergenceError):
        for _ in range(50):
            sim.step(1e10, 0.0)
