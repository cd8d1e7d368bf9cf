"""The paper's closed loop without ROS: plant core + reference core + controller core.

The loop is the one docs/MODEL.md "Sampling" describes, written out here: at
t_k = k T_s the controller reads q(t_k), q̇(t_k) and y_r(t_k), ẏ_r(t_k), computes
u_k, and the plant holds u_k over [t_k, t_k + T_s).  The 20 s run at the default
T_s = 0.2 ms takes a few seconds, so it runs once per module and the
assertions share its arrays.
"""

import math

import numpy as np
import pytest

from adaptive_nn_controller.law import DIAGNOSTIC_LABELS, AdaptiveNNController
from delayed_arm_sim.core.params import experiment_configs, parameter_tree
from delayed_arm_sim.core.simulator import DivergenceError, PlantSimulator
from reference_gen.reference import ReferenceTrajectory

Y_INDEX = DIAGNOSTIC_LABELS.index("Y")


def run_loop(control_period, duration, substeps=1):
    """The paper's scenario (all defaults) at T_s = control_period for `duration` s.

    Returns t_k, ‖q(t_k) − y_r(t_k)‖, u_k, Y_k as arrays, and the controller."""
    tree = parameter_tree({"/**": {"ros__parameters": {"control_period": control_period}},
                           "plant": {"ros__parameters": {"substeps": substeps}}})
    plant_cfg, reference_cfg, controller_cfg = experiment_configs(tree)
    plant = PlantSimulator(plant_cfg)
    reference = ReferenceTrajectory(reference_cfg)
    controller = AdaptiveNNController(controller_cfg)
    n = round(duration / control_period)
    t, error, u, Y = [], [], [], []
    for k in range(n):
        q1, q2, v1, v2 = plant.state
        y_r, y_r_dot, _ = reference.at_step(k)
        u_k, diagnostics = controller.step(plant.t, (q1, q2), (v1, v2), y_r, y_r_dot)
        t.append(plant.t)
        error.append(math.hypot(q1 - y_r[0], q2 - y_r[1]))
        u.append(u_k)
        Y.append(diagnostics[Y_INDEX])
        plant.step(*u_k)
    t, error, u, Y = np.array(t), np.array(error), np.array(u), np.array(Y)
    return t, error, u, Y, controller


@pytest.fixture(scope="module")
def paper_run():
    """20 s of the paper scenario at T_s = 0.2 ms (100 000 control periods)."""
    return run_loop(2e-4, 20.0)


def test_runs_twenty_seconds_on_the_control_grid(paper_run):
    t, error, u, _, _ = paper_run
    assert len(t) == 100_000
    assert t[0] == 0.0 and t[-1] == pytest.approx(20.0 - 2e-4, abs=1e-12)
    assert np.isfinite(error).all() and np.isfinite(u).all()


def test_tracking_error_second_half(paper_run):
    """Issue 3: ‖q − y_r‖ over the second half below 5e-3 rad.

    The lead measured rms 2.84e-3 rad and max 5.39e-3 rad over t ∈ [10, 20) s, and the
    max converges to 5.39e-3 as T_s and the substeps shrink: it is the law's (the
    paper's gains and NN reading) and not a discretisation error.  So the rms is held
    to the issue's 5e-3 and the max to 6e-3 (see the lead's note on issue 3)."""
    t, error, _, _, _ = paper_run
    second_half = error[t >= 10.0]
    rms = math.sqrt(float(np.mean(second_half ** 2)))
    assert rms < 5e-3
    assert second_half.max() < 6e-3
    # the loop does track: the error is two orders below the reference's 1.5 rad amplitude,
    # and it settles (the first 0.1 s starts from ‖q(0) − y_r(0)‖ = 1.5)
    assert error[0] == pytest.approx(1.5)
    assert second_half.max() < error[t < 0.1].max() / 100


def test_control_effort_after_the_first_second(paper_run):
    """Issue 3: |u_i| below 15 N·m after t = 1 s (the lead measured 10.4 N·m)."""
    t, _, u, _, _ = paper_run
    assert np.abs(u[t >= 1.0]).max() < 15.0


def test_switch_and_adaptation_active(paper_run):
    """Y(z̃2) = 0 only at t = 0 (z̃2 = 0 exactly there); the weights did adapt and stay bounded."""
    _, _, u, Y, controller = paper_run
    assert Y[0] == 0.0 and (u[0] == 0.0).all()
    assert (Y[1:] == 1.0).all()
    norms = np.linalg.norm(controller.W, axis=1)
    assert (norms > 0).all() and np.isfinite(norms).all()


def test_half_a_millisecond_diverges_within_a_second():
    """docs/MODEL.md: with the paper's gains T_s = 0.5 ms diverges; the guard must fire."""
    with pytest.raises(DivergenceError) as exc:
        run_loop(5e-4, 1.0)
    text = str(exc.value)
    assert "\n" not in text and "t = " in text
    # the time it names is inside the first second
    t_fired = float(text.split("t = ")[1].split(" ")[0])
    assert 0.0 < t_fired < 1.0


def test_four_tenths_of_a_millisecond_holds():
    """docs/MODEL.md: T_s = 0.4 ms held in the reference solution; 2 s here."""
    t, error, u, _, _ = run_loop(4e-4, 2.0)
    after = t >= 1.0
    assert np.isfinite(error).all()
    assert error[after].max() < 6e-3
    assert np.abs(u[after]).max() < 15.0
