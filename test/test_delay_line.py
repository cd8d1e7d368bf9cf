"""The variable transport delay q_d,i(t) = q_i(t − ϑ_i(t)) (docs/MODEL.md, "Time-varying delays").

Known signals are written into the delay line on its grid t_j = j·h and read
back at t − ϑ(t); the expected value is the signal itself at t − ϑ (or q(0)
for t − ϑ < 0), computed in the test.  Linear interpolation of a signal x
errs by at most h²/8 · max|ẍ| between samples, which is the tolerance.
"""

import math
import tracemalloc

import pytest

from delayed_arm_sim.core.delay_line import VariableDelayLine
from delayed_arm_sim.core.signals import ClampedSinusoid

H = 1e-3                       # sample period of most tests
ROUNDING = 1e-13               # float noise on values of order 1


def x1(t):                     # joint 1 signal: 0.3 + sin(2t), |ẍ1| ≤ 4
    return 0.3 + math.sin(2.0 * t)


def x2(t):                     # joint 2 signal: cos(3t), |ẍ2| ≤ 9
    return math.cos(3.0 * t)


BOUND = (H * H / 8 * 4.0 + ROUNDING, H * H / 8 * 9.0 + ROUNDING)


def filled(h, max_delay, n, f1=x1, f2=x2):
    """A delay line holding f(j h) for j = 0..n (sample 0 is the initial state)."""
    line = VariableDelayLine(h, max_delay, (f1(0.0), f2(0.0)))
    for j in range(1, n + 1):
        line.push(f1(j * h), f2(j * h))
    return line


def expected(f, t_query):
    return f(0.0) if t_query <= 0.0 else f(t_query)


# ------------------------------------------------------------------ ϑ(t) itself


def test_clamped_sinusoid_paper_delays_by_hand():
    """ϑ1 = clamp(1.5 sin(0.8 t), 0, 1.5), ϑ2 = clamp(0.7 cos(1.2 t), 0, 1.5) (reading 1)."""
    d = ClampedSinusoid([1.5, 0.7], [0.8, 1.2], [0.0, math.pi / 2], [0.0, 0.0], 1.5)
    assert d.value(0.0) == (0.0, pytest.approx(0.7, rel=1e-15))
    # 0.8 t = π/2: ϑ1 = 1.5 (the top, exactly at ϑ_max);  1.2 t = 1.2 π/1.6 = 3π/4: ϑ2 < 0 -> 0
    assert d.value(math.pi / 1.6) == (pytest.approx(1.5, rel=1e-15), 0.0)
    # 0.8 t = 3π/2: 1.5 sin = −1.5 -> 0;  1.2 t = 9π/4: 0.7 cos(π/4) = 0.7/√2
    assert d.value(3 * math.pi / 1.6) == (0.0, pytest.approx(0.7 / math.sqrt(2), rel=1e-12))


def test_clamped_sinusoid_upper_clamp():
    # 0.6 + 0.5 sin(π/2) = 1.1 > 1.0 -> 1.0;  0.2 + 0.3 sin(π/2 + π/2) = 0.2 + 0.3 · 0 = 0.2
    d = ClampedSinusoid([0.5, 0.3], [1.0, 1.0], [0.0, math.pi / 2], [0.6, 0.2], 1.0)
    th1, th2 = d.value(math.pi / 2)
    assert th1 == 1.0
    assert th2 == pytest.approx(0.2, rel=1e-12)


# ------------------------------------------------------------------ reading back


def test_time_varying_delay_shifts_the_signal():
    """Both clamps, the unclamped range and t − ϑ < 0, over 10 s of samples."""
    # ϑ1 = clamp(0.6 + 0.5 sin 0.8t, 0, 1) spans [0.1, 1.0] with the top clamped;
    # ϑ2 = clamp(0.2 + 0.3 cos 1.2t, 0, 1) spans [0, 0.5] with the bottom clamped.
    theta = ClampedSinusoid([0.5, 0.3], [0.8, 1.2], [0.0, math.pi / 2], [0.6, 0.2], 1.0)
    line = VariableDelayLine(H, 1.0, (x1(0.0), x2(0.0)))
    seen = {"top": 0, "zero": 0, "before_start": 0, "inside": 0}
    worst = [0.0, 0.0]
    for n in range(1, 10_001):
        t = n * H
        line.push(x1(t), x2(t))
        th1, th2 = theta.value(t)
        for joint, (th, f) in enumerate(((th1, x1), (th2, x2))):
            got = line.read(joint, t - th, t, f(t))
            if th == 0.0:
                seen["zero"] += 1
                assert got == f(t)                 # zero delay: exactly the current value
                continue
            seen["top" if th == 1.0 else "inside"] += 1
            if t - th < 0:
                seen["before_start"] += 1
                assert got == f(0.0)               # before t = 0: the initial state, exactly
                continue
            err = abs(got - f(t - th))
            worst[joint] = max(worst[joint], err)
            assert err <= BOUND[joint], (joint, t, th, got, f(t - th))
    assert all(count > 100 for count in seen.values()), seen
    # the bound is not vacuous: the interpolation error does reach a good part of it
    assert worst[0] > 0.1 * BOUND[0] and worst[1] > 0.1 * BOUND[1]


def test_paper_delays_on_a_sinusoid():
    """The paper's ϑ(t) (clamped at 0 half the time, touching ϑ_max = 1.5) at h = T_s = 0.2 ms."""
    h = 2e-4
    theta = ClampedSinusoid([1.5, 0.7], [0.8, 1.2], [0.0, math.pi / 2], [0.0, 0.0], 1.5)
    line = VariableDelayLine(h, 1.5, (x1(0.0), x2(0.0)))
    bound = (h * h / 8 * 4.0 + ROUNDING, h * h / 8 * 9.0 + ROUNDING)
    for n in range(1, 50_001):                      # 10 s
        t = n * h
        line.push(x1(t), x2(t))
        if n % 7:
            continue
        th = theta.value(t)
        for joint, f in enumerate((x1, x2)):
            got = line.read(joint, t - th[joint], t, f(t))
            assert abs(got - expected(f, t - th[joint])) <= bound[joint], (joint, t, th)


def test_delay_up_to_max_delay_is_kept():
    """A query exactly ϑ_max back (and one sample less) is still inside the ring."""
    line = filled(H, 0.5, 5000)
    t = 5000 * H
    for th in (0.5, 0.5 - H, 0.5 - 0.3 * H):
        assert abs(line.read(0, t - th, t, x1(t)) - x1(t - th)) <= BOUND[0]
    # during an RK4 stage half a step later, ϑ_max back is inside too
    tm = t + H / 2
    assert abs(line.read(1, tm - 0.5, tm, x2(tm)) - x2(tm - 0.5)) <= BOUND[1]


def test_older_than_the_history_is_refused_in_one_line():
    line = filled(H, 0.5, 5000)
    with pytest.raises(ValueError) as exc:
        line.read(0, 5000 * H - 0.6, 5000 * H, 0.0)
    assert "\n" not in str(exc.value)


def test_linear_signal_is_reproduced_for_any_delay():
    """Linear interpolation is exact on a straight line, in every interval, including
    the newest one between the last sample and the integrator stage being evaluated."""
    def line_signal(t):
        return 0.25 + 0.5 * t
    line = filled(H, 1.0, 3000, line_signal, line_signal)
    t_last = 3000 * H
    for t_now in (t_last, t_last + 0.25 * H, t_last + 0.5 * H, t_last + H):
        q_now = line_signal(t_now)
        for th in (0.0, 0.1 * H, 0.4 * H, 0.5 * H, 0.9 * H, 1.7 * H, 0.3, 0.7777, 1.0):
            got = line.read(1, t_now - th, t_now, q_now)
            assert got == pytest.approx(line_signal(t_now - th), abs=1e-14), (t_now, th)


def test_newest_interval_interpolates_towards_the_stage_state():
    """ϑ shorter than the time since the last sample: between q(t_last) and the stage's q."""
    line = filled(H, 1.0, 2000)
    t_last = 2000 * H
    t_now = t_last + H / 2                     # an RK4 midpoint stage
    for th in (0.0, 0.1 * H, 0.25 * H, 0.49 * H):
        got = line.read(0, t_now - th, t_now, x1(t_now))
        # interpolation error over an interval of H/2: (H/2)²/8 · 4
        assert abs(got - x1(t_now - th)) <= (H / 2) ** 2 / 8 * 4.0 + ROUNDING


def test_zero_delay_is_the_current_value_at_samples():
    line = filled(H, 1.0, 1234)
    t = 1234 * H
    assert line.read(0, t, t, x1(t)) == x1(t)
    assert line.read(1, t, t, x2(t)) == x2(t)


def test_zero_delay_at_sample_instant_ignores_the_stage_value():
    # at t_now = t_last the stored sample is the answer, whatever q_now says
    line = VariableDelayLine(H, 1.0, (0.0, 0.0))
    line.push(0.3, -0.3)
    assert line.read(0, H, H, 99.0) == 0.3
    assert line.read(1, H, H, 99.0) == -0.3


def test_zero_delay_inside_a_stage_is_exactly_the_stage_value():
    line = VariableDelayLine(H, 1.0, (0.0, 0.0))
    line.push(0.3, 0.3)
    t_now = 1.5 * H
    assert line.read(0, t_now, t_now, 0.814625) == 0.814625


def test_zero_delay_inside_a_stage_within_one_ulp():
    line = VariableDelayLine(H, 1.0, (0.0, 0.0))
    line.push(0.3, 0.3)
    t_now = 1.5 * H
    assert abs(line.read(0, t_now, t_now, 0.814625) - 0.814625) <= math.ulp(0.814625)


def test_before_time_zero_is_the_initial_state():
    line = VariableDelayLine(H, 1.5, (0.25, -0.75))
    for j in range(1, 101):
        line.push(1.0 + j, 2.0 + j)
    t = 100 * H
    for th in (t + 1e-12, t + 0.2, 1.5):
        assert line.read(0, t - th, t, 0.0) == 0.25
        assert line.read(1, t - th, t, 0.0) == -0.75
    # exactly t − ϑ = 0: sample 0, which is q(0)
    assert line.read(0, 0.0, t, 0.0) == 0.25


def rough_line(h, n):
    """Samples v_j = sin(0.37 j) that jump by up to 0.37 per sample, so that any
    interpolation weight off 0 or 1 shows in the value read back."""
    values = [math.sin(0.37 * j) for j in range(n + 1)]
    line = VariableDelayLine(h, 1.5, (values[0], values[0]))
    for v in values[1:]:
        line.push(v, v)
    return line, values


def test_whole_number_of_samples_on_a_binary_grid_is_exact():
    """h = 2⁻¹⁰ s: t_n − m h is exact in binary, so the stored sample comes back as is."""
    h = 2.0 ** -10
    line, v = rough_line(h, 1500)
    t = 1500 * h
    for m in range(0, 1500, 7):
        assert line.read(0, t - m * h, t, v[-1]) == v[1500 - m]
        assert line.read(1, t - m * h, t, v[-1]) == v[1500 - m]


def test_whole_number_of_samples_at_0_2_ms_within_rounding():
    h = 2e-4
    line, v = rough_line(h, 2999)
    t = 2999 * h
    for m in range(0, 2999):
        assert abs(line.read(0, t - m * h, t, v[-1]) - v[2999 - m]) <= 1e-12


def test_whole_number_of_samples_at_0_2_ms_is_exact():
    h = 2e-4
    line, v = rough_line(h, 2999)
    t = 2999 * h
    assert (t - 3 * h) / h != 2996              # the float arithmetic the read sees
    assert line.read(0, t - 3 * h, t, v[-1]) == v[2996]


# ------------------------------------------------------------------ memory


def test_memory_is_fixed_over_a_million_pushes():
    h = 2e-4
    line = VariableDelayLine(h, 1.5, (0.0, 0.0))
    capacity = line.capacity
    assert capacity == math.ceil(1.5 / h) + 3 == 7503
    buffer, size = line.hist, line.hist.nbytes
    assert size == 8 * (2 * capacity + 5)          # two rings and five numbers, float64
    for j in range(1, 1_000_001):
        line.push(j * 1e-6, -j * 1e-6)
    assert line.hist is buffer and line.hist.nbytes == size
    assert line.last_time == pytest.approx(1_000_000 * h)
    # the newest sample is still read back
    t = line.last_time
    assert line.read(0, t, t, 0.0) == 1_000_000 * 1e-6
    # pushing more allocates nothing that stays
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for j in range(100_000):
            line.push(0.5 + j * 1e-6, -0.5 - j * 1e-6)
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert after - before < 4096


def test_invalid_sample_period_refused():
    with pytest.raises(ValueError):
        VariableDelayLine(0.0, 1.0, (0.0, 0.0))
