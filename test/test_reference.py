"""y_r, ẏ_r, ÿ_r (assumption 1, docs/MODEL.md "Reference"): the paper's y_r = [1.5 sin t, 1.5 cos t].

Values at hand-picked times, and the derivatives against central finite
differences of the value itself over random sinusoids.
"""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delayed_arm_sim.core.params import node_parameters, parameter_tree, CONFIGS
from delayed_arm_sim.core.signals import Sinusoid
from reference_gen.reference import ReferenceTrajectory

TINY = 1e-15          # cos(π/2) = 6.1e-17 in floating point, not 0


def trajectory(control_period=None, **params):
    overrides = {"reference": {"ros__parameters": params}}
    if control_period is not None:
        overrides["/**"] = {"ros__parameters": {"control_period": control_period}}
    return ReferenceTrajectory(CONFIGS["reference"](node_parameters(parameter_tree(overrides),
                                                                "reference")))


PAPER = trajectory()


def close(pair, expected, tol=1e-14):
    return all(abs(a - b) <= tol for a, b in zip(pair, expected))


def test_paper_reference_at_t0():
    # y = (1.5 sin 0, 1.5 cos 0) = (0, 1.5);  ẏ = (1.5 cos 0, −1.5 sin 0) = (1.5, 0);
    # ÿ = (−1.5 sin 0, −1.5 cos 0) = (0, −1.5)
    y, yd, ydd = PAPER.sample(0.0)
    assert y[0] == 0.0 and y[1] == 1.5
    assert yd[0] == 1.5 and abs(yd[1]) < TINY
    assert ydd[0] == 0.0 and ydd[1] == -1.5


def test_paper_reference_at_half_pi():
    # t = π/2: y = (1.5, 0), ẏ = (0, −1.5), ÿ = (−1.5, 0)
    y, yd, ydd = PAPER.sample(math.pi / 2)
    assert close(y, (1.5, 0.0)) and close(yd, (0.0, -1.5)) and close(ydd, (-1.5, 0.0))


def test_paper_reference_at_sixth_pi():
    # t = π/6: sin = 1/2, cos = √3/2 = 0.8660254037844386:
    # y = (0.75, 1.299038105676658), ẏ = (1.299038105676658, −0.75), ÿ = (−0.75, −1.299038105676658)
    r = 1.5 * 0.8660254037844386
    y, yd, ydd = PAPER.sample(math.pi / 6)
    assert close(y, (0.75, r)) and close(yd, (r, -0.75)) and close(ydd, (-0.75, -r))


def test_paper_reference_at_pi():
    # t = π: y = (0, −1.5), ẏ = (−1.5, 0), ÿ = (0, 1.5)
    y, yd, ydd = PAPER.sample(math.pi)
    assert close(y, (0.0, -1.5)) and close(yd, (-1.5, 0.0)) and close(ydd, (0.0, 1.5))


def test_at_step_is_on_the_control_grid():
    # k = 5000 at T_s = 0.2 ms is t = 1 s: y = (1.5 sin 1, 1.5 cos 1)
    #   = (1.5 · 0.8414709848078965, 1.5 · 0.5403023058681398)
    y, yd, _ = PAPER.at_step(5000)
    assert close(y, (1.5 * 0.8414709848078965, 1.5 * 0.5403023058681398))
    assert close(yd, (1.5 * 0.5403023058681398, -1.5 * 0.8414709848078965))
    # at 0.4 ms, step 2500 is the same instant
    assert trajectory(0.0004).at_step(2500) == PAPER.at_step(5000)


def test_offset_amplitude_frequency_phase():
    # y1 = 0.2 + 0.5 sin(2 t + 0), y2 = −1 + 3 sin(0.5 t + π) at t = π/4:
    # y1 = 0.2 + 0.5 · 1 = 0.7, ẏ1 = 0.5 · 2 · cos(π/2) = 0, ÿ1 = −0.5 · 4 · 1 = −2
    # y2 = −1 + 3 sin(9π/8) = −1 − 3 · 0.3826834323650898, ẏ2 = 1.5 cos(9π/8), ÿ2 = −0.75 sin(9π/8)
    ref = trajectory(amplitude=[0.5, 3.0], frequency=[2.0, 0.5], phase=[0.0, math.pi],
                     offset=[0.2, -1.0])
    y, yd, ydd = ref.sample(math.pi / 4)
    s, c = 0.3826834323650898, 0.9238795325112867          # sin(π/8), cos(π/8)
    assert close(y, (0.7, -1.0 - 3.0 * s))
    assert close(yd, (0.0, -1.5 * c))
    assert close(ydd, (-2.0, 0.75 * s))


sinusoids = st.tuples(
    st.tuples(st.floats(-3, 3), st.floats(-3, 3)),        # amplitude
    st.tuples(st.floats(0.0, 5), st.floats(0.0, 5)),      # frequency
    st.tuples(st.floats(-4, 4), st.floats(-4, 4)),        # phase
    st.tuples(st.floats(-2, 2), st.floats(-2, 2)),        # offset
)


@settings(max_examples=200, deadline=None)
@given(sinusoids, st.floats(0.0, 100.0))
def test_derivatives_match_central_differences(params, t):
    """ẏ ≈ (y(t+e) − y(t−e)) / 2e and ÿ ≈ (ẏ(t+e) − ẏ(t−e)) / 2e, error ≤ e² a ω³ / 6."""
    signal = Sinusoid(*params)
    e = 1e-5
    _, yd, ydd = signal.with_derivatives(t)
    yp, ydp, _ = signal.with_derivatives(t + e)
    ym, ydm, _ = signal.with_derivatives(t - e)
    for i in (0, 1):
        a, w = abs(params[0][i]), params[1][i]
        tol = e * e * a * w ** 3 / 6 + 1e-8 * (1 + a * w * w)
        assert (yp[i] - ym[i]) / (2 * e) == pytest.approx(yd[i], abs=tol)
        assert (ydp[i] - ydm[i]) / (2 * e) == pytest.approx(ydd[i], abs=tol * (1 + w))


@settings(max_examples=100, deadline=None)
@given(sinusoids, st.floats(0.0, 100.0))
def test_value_is_the_same_through_both_entry_points(params, t):
    signal = Sinusoid(*params)
    assert signal.value(t) == signal.with_derivatives(t)[0]
