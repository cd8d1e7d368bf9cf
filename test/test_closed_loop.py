"""The paper's closed loop without ROS: ``core.closed_loop.simulate``.

The loop is the one docs/MODEL.md "Sampling" describes: at t_k = k T_s the
controller reads q(t_k), q̇(t_k) and y_r(t_k), ẏ_r(t_k), computes u_k, and the
plant holds u_k over [t_k, t_k + T_s).  ``simulate`` runs it compiled; the
20 s run at the default T_s = 0.2 ms runs once per module and the assertions
share its arrays.  The same loop in plain Python (``NUMBA_DISABLE_JIT=1``)
gives the same samples.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
from delayed_arm_sim.run.closed_loop import simulate
from delayed_arm_sim.core.params import experiment_configs, parameter_tree

Y_INDEX = DIAGNOSTIC_LABELS.index("Y")
ROOT = Path(__file__).resolve().parents[1]


def configs(control_period, duration, substeps=1, **plant):
    tree = parameter_tree({"/**": {"ros__parameters": {"control_period": control_period}},
                           "plant": {"ros__parameters": {"substeps": substeps,
                                                         "duration": duration, **plant}}})
    return experiment_configs(tree)


def run_loop(control_period, duration, substeps=1):
    """The paper's scenario (all defaults) at T_s = control_period for `duration` s.

    Returns t_k, ‖q(t_k) − y_r(t_k)‖, u_k, Y_k as arrays, and the result."""
    result = simulate(*configs(control_period, duration, substeps))
    t = result.t_ns / 1e9
    error = np.hypot(*(result.q - result.y_r).T)
    diag_every = experiment_configs(parameter_tree())[2].diagnostics_every
    Y = result.diagnostics[:, Y_INDEX]
    return t, error, result.u, (Y, diag_every), result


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
    _, _, u, (Y, _), result = paper_run
    assert Y[0] == 0.0 and (u[0] == 0.0).all()
    assert (Y[1:] == 1.0).all()
    norms = result.diagnostics[-1, [DIAGNOSTIC_LABELS.index("W1_norm"),
                                    DIAGNOSTIC_LABELS.index("W2_norm")]]
    assert (norms > 0).all() and np.isfinite(norms).all()


def test_series_layout(paper_run):
    """One row per sample; the held torque is the command of the sample before; the
    diagnostics on every diagnostics_every-th sample; the reference on the grid."""
    t, _, u, (_, every), result = paper_run
    assert result.steps == 100_000 and result.error is None and result.diverged_at is None
    assert result.t_ns.dtype == np.int64 and result.t_ns[1] - result.t_ns[0] == 200_000
    assert result.control_period_ns == 200_000
    assert (result.effort_held[0] == 0.0).all()
    np.testing.assert_array_equal(result.effort_held[1:], u[:-1])   # no effort limit
    np.testing.assert_array_equal(result.diagnostics_t_ns, result.t_ns[::every])
    assert result.diagnostics.shape == (20_000, len(DIAGNOSTIC_LABELS))
    # y_r = (1.5 sin t, 1.5 cos t) and its derivatives, at t_k
    np.testing.assert_allclose(result.y_r, np.c_[1.5 * np.sin(t), 1.5 * np.cos(t)],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.y_r_dot, np.c_[1.5 * np.cos(t), -1.5 * np.sin(t)],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.y_r_ddot, -result.y_r, rtol=0, atol=1e-12)
    # diagnostics z1 = q − y_r at their samples
    z1 = result.diagnostics[:, :2]
    np.testing.assert_allclose(z1, (result.q - result.y_r)[::every], rtol=0, atol=1e-15)


def test_half_a_millisecond_diverges_within_a_second():
    """docs/MODEL.md: with the paper's gains T_s = 0.5 ms diverges; the guard must fire,
    and the arrays end with the sample whose command made the plant diverge."""
    _, error, u, _, result = run_loop(5e-4, 1.0)
    text = result.error
    assert text is not None and "\n" not in text and "t = " in text
    # the time it names is inside the first second, and is diverged_at
    t_fired = float(text.split("t = ")[1].split(" ")[0])
    assert 0.0 < t_fired < 1.0
    assert result.diverged_at == pytest.approx(t_fired, abs=1e-4)
    assert result.steps < 2000 and len(u) == len(error) == len(result.t_ns) == result.steps
    assert result.t_ns[-1] == (result.steps - 1) * 500_000
    assert np.isfinite(u).all()


def test_four_tenths_of_a_millisecond_holds():
    """docs/MODEL.md: T_s = 0.4 ms held in the reference solution; 2 s here."""
    t, error, u, _, _ = run_loop(4e-4, 2.0)
    after = t >= 1.0
    assert np.isfinite(error).all()
    assert error[after].max() < 6e-3
    assert np.abs(u[after]).max() < 15.0


@pytest.mark.processes
def test_plain_python_gives_the_same_samples(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same functions as plain Python: 0.1 s of the loop
    both ways (two fresh processes) agree to 1e-12 in every series."""
    script = tmp_path / "loop.py"
    script.write_text(
        "import json, sys\n"
        "from delayed_arm_sim.run.closed_loop import simulate\n"
        "from delayed_arm_sim.core.params import experiment_configs, parameter_tree\n"
        "tree = parameter_tree({'plant': {'ros__parameters': {'duration': 0.1}}})\n"
        "r = simulate(*experiment_configs(tree))\n"
        "json.dump({k: getattr(r, k).tolist() for k in ('q', 'qdot', 'u', 'y_r', 'effort_held',"
        " 'diagnostics')}, sys.stdout)\n")
    runs = {}
    for mode in ("0", "1"):
        env = {**os.environ, "NUMBA_DISABLE_JIT": mode, "PYTHONPATH": str(ROOT)}
        out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                             text=True, timeout=600, check=True, cwd=tmp_path).stdout
        runs[mode] = {k: np.array(v) for k, v in json.loads(out).items()}
    compiled, plain = runs["0"], runs["1"]
    assert compiled["u"].shape == (500, 2)
    assert np.abs(compiled["u"]).max() > 1.0            # the loop did something
    for key, values in compiled.items():
        np.testing.assert_allclose(plain[key], values, rtol=0, atol=1e-12, err_msg=key)


def test_single_steps_in_lockstep_order_give_the_same_samples():
    """The nodes' route: the plant, reference and law objects stepped one sample at a
    time in lockstep order reproduce ``simulate`` exactly (same functions, same order)."""
    from delayed_arm_sim.core.law_interface import Controller
    from delayed_arm_sim.core.simulator import PlantSimulator
    from reference_gen.reference import ReferenceTrajectory

    plant_cfg, ref_cfg, ctl_cfg = configs(2e-4, 0.2)
    result = simulate(plant_cfg, ref_cfg, ctl_cfg)
    plant, ref, law = (PlantSimulator(plant_cfg), ReferenceTrajectory(ref_cfg),
                       Controller(ctl_cfg))
    for k in range(result.steps):
        q1, q2, v1, v2 = plant.state
        assert (q1, q2, v1, v2) == (*result.q[k], *result.qdot[k])
        assert plant.effort == tuple(result.effort_held[k])
        y, yd, _ = ref.at_step(k)
        u, diagnostics = law.step(plant.t_ns / 1e9, (q1, q2), (v1, v2), y, yd)
        assert u == tuple(result.u[k])
        if k % ctl_cfg.diagnostics_every == 0:
            assert diagnostics == tuple(result.diagnostics[k // ctl_cfg.diagnostics_every])
        plant.step(*u)
