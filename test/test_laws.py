"""Plug-in laws (core/law_interface.py, docs/LAWS.md): found by name, their
parameters under controller.<law>.*, run by the one compiled loop, and each
kind of bad law refused in one line naming it."""

from __future__ import annotations

import copy
import os
import re
import subprocess
import sys
import textwrap
import uuid

import numpy as np
import pytest

from delayed_arm_sim.core import params as P
from delayed_arm_sim.core.law_interface import Controller, LawError, installed, load_law
from delayed_arm_sim.core.params import ParameterError, experiment_configs, parameter_tree
from delayed_arm_sim.run.closed_loop import simulate
from delayed_arm_sim.sweep.spec import check_key

#: A law u = −gain · (q − y_r), diagnostics z1; ``{body}`` replaces its step's body.
LAW = '''
import numpy as np
from numba import njit
from delayed_arm_sim.core.law_interface import STEP

PARAMETERS = {parameters}
DIAGNOSTIC_LABELS = ("z1.joint1", "z1.joint2")

def params(config):
    return {params}

def state(config):
    return np.zeros(1)

@njit({signature})
def step(S, C, t, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out):
{body}
'''
GAIN = '{"gain": {"type": "float", "default": 3.0, "bounds": "> 0", "live": True, "text": "K"}}'
BODY = """    S[0] += 1.0
    out[0], out[1] = -C[0] * (q1 - y1), -C[0] * (q2 - y2)
    out[2], out[3] = q1 - y1, q2 - y2"""


@pytest.fixture(autouse=True)
def _own_table():
    """The controller's table as before each test (a test's laws add to it)."""
    specs, defaults = dict(P.SPECS["controller"]), copy.deepcopy(P.DEFAULTS["controller"])
    yield
    P.SPECS["controller"], P.DEFAULTS["controller"] = specs, defaults
    load_law.cache_clear()


def a_law(tmp_path, monkeypatch, *, parameters=GAIN, params="np.array([config.gain])",
          signature="STEP", body=BODY, text=None) -> str:
    """A new module holding a law; its (fresh) name."""
    name = f"law_{uuid.uuid4().hex[:8]}"
    source = text if text is not None else LAW.format(
        parameters=parameters, params=params, signature=signature, body=body)
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(source))
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def configs(duration=0.01, **controller):
    return experiment_configs(parameter_tree({
        "plant": {"ros__parameters": {"duration": duration}},
        "controller": {"ros__parameters": controller}}))


def refused(name, pattern):
    with pytest.raises(LawError, match=pattern) as info:
        load_law(name)
    assert "\n" not in str(info.value)


def test_the_three_shipped_laws_are_entry_points():
    assert {"adaptive_nn", "pd_gravity", "computed_torque"} <= set(installed())
    assert load_law("adaptive_nn").labels[-3:] == ("W1_norm", "W2_norm", "Y")


def test_a_module_law_runs_with_its_parameters_under_its_name(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch)
    plant, ref, ctl = configs(law=name, **{name: {"gain": 2.0}})
    result = simulate(plant, ref, ctl)
    # u_k = −2 (q − y_r) at every sample, z1 its diagnostics
    np.testing.assert_array_equal(result.u, -2.0 * (result.q - result.y_r))
    assert result.diagnostic_labels == ("z1.joint1", "z1.joint2")
    np.testing.assert_array_equal(result.diagnostics, (result.q - result.y_r)[::5])
    # its default, checked as any other parameter, sweepable as any other key
    assert configs(law=name)[2].__dict__[f"{name}_gain"] == 3.0
    with pytest.raises(ParameterError, match=rf"^controller\.{name}\.gain: must be > 0, got -1"):
        configs(law=name, **{name: {"gain": -1.0}})
    assert check_key(parameter_tree(), f"controller.{name}.gain") == 3.0


def test_the_controller_object_keeps_the_state_and_takes_live_gains(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch)
    ctl = Controller(configs(law=name)[2])
    assert ctl.step(0.0, (0.5, 0.0), (0, 0), (0.0, 0.0), (0, 0))[0] == (-1.5, 0.0)
    ctl.set_gains(configs(law=name, **{name: {"gain": 1.0}})[2])
    u, d = ctl.step(0.1, (0.5, 0.0), (0, 0), (0.0, 0.0), (0, 0))
    assert u == (-0.5, 0.0) and d == (0.5, 0.0) and ctl.state[0] == 2.0
    with pytest.raises(ValueError, match="does not follow"):
        ctl.step(0.1, (0.5, 0.0), (0, 0), (0.0, 0.0), (0, 0))


def test_a_law_that_cannot_be_found():
    with pytest.raises(ParameterError, match=r"^controller\.law: no law 'no_such_law_x': "
                                             r"neither an entry point of delayed_arm_sim\.laws"):
        configs(law="no_such_law_x")
    with pytest.raises(ParameterError, match=r"^controller\.law: must be an entry point"):
        load_law("not a name")


def test_a_law_whose_import_fails(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch, text="import no_such_dependency_x\n")
    refused(name, rf"^the law {name}: its import failed: ModuleNotFoundError: "
                  r"No module named 'no_such_dependency_x'$")


def test_a_law_lacking_a_piece(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch, text="PARAMETERS = {}\ndef params(c): pass\n")
    refused(name, rf"^the law {name} lacks state, step, DIAGNOSTIC_LABELS \(docs/LAWS\.md\)$")


def test_a_step_that_does_not_compile_quotes_numba(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch, signature="", body='    out[0] = q1 + "text"')
    refused(name, rf"^the law {name}: step does not compile: TypingError: Failed in "
                  r"nopython mode pipeline")


def test_a_step_of_another_signature(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch, text=(
        "from numba import njit\nPARAMETERS = {}\nDIAGNOSTIC_LABELS = ()\n"
        "params = state = None\n@njit('void(float64)')\ndef step(t):\n    pass\n"))
    refused(name, rf"^the law {name}: step is compiled for \(float64\), not law_interface\.STEP$")


@pytest.mark.parametrize("labels", ["None", "3"])
def test_diagnostic_labels_that_are_not_a_list(tmp_path, monkeypatch, labels):
    source = LAW.format(parameters=GAIN, params="np.array([config.gain])", signature="STEP",
                        body=BODY).replace('("z1.joint1", "z1.joint2")', labels)
    name = a_law(tmp_path, monkeypatch, text=source)
    refused(name, rf"^the law {name}: DIAGNOSTIC_LABELS must be a list of strings$")


@pytest.mark.parametrize("parameters, pattern", [
    ('{"gain": {"type": "float", "default": -1.0, "bounds": "> 0"}}',
     r"PARAMETERS: controller\.gain: its default: must be > 0, got -1\.0"),
    ('{"gain": {"type": "complex", "default": 1}}', r"PARAMETERS: controller\.gain: type: must"),
    ('{"k1": {"type": "float", "default": 1.0}}', r"parameter 'k1': the controller already has"),
    ('{"nominal.gravity": {"type": "float", "default": 1.0}}',
     r"parameter 'nominal\.gravity': the controller already has"),
])
def test_a_bad_parameter_declaration(tmp_path, monkeypatch, parameters, pattern):
    name = a_law(tmp_path, monkeypatch, parameters=parameters)
    refused(name, rf"^the law {name}: {pattern}")


@pytest.mark.parametrize("params, pattern", [
    ("1 / 0", r"params\(config\) failed: ZeroDivisionError: division by zero$"),
    ("[config.gain]", r"params\(config\) must give a 1-D float64 array, got list"),
    ("np.array([1, 2])", r"params\(config\) must give a 1-D float64 array, got ndarray int64"),
])
def test_params_that_fail_or_are_not_arrays(tmp_path, monkeypatch, params, pattern):
    name = a_law(tmp_path, monkeypatch, params=params)
    plant, ref, ctl = configs(law=name)
    with pytest.raises(LawError, match=rf"^the law {name}: {pattern}"):
        simulate(plant, ref, ctl)


def test_a_non_finite_command_names_the_law(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch, body="    out[0] = np.inf\n    out[1] = 0.0")
    result = simulate(*configs(law=name))
    assert result.steps == 1
    assert result.error == (f"plant diverged at t = 0.0000 s: non-finite command (inf, 0.0) "
                            f"of the law {name}")


def test_a_diverging_law_says_so_as_before(tmp_path, monkeypatch):
    name = a_law(tmp_path, monkeypatch, body="    out[0] = 1e9\n    out[1] = 0.0")
    result = simulate(*configs(0.2, law=name))
    assert result.error.startswith("plant diverged at t = ") and "max_speed" in result.error


@pytest.mark.processes
@pytest.mark.parametrize("mode", [[], ["--headless"]], ids=["graph", "headless"])
def test_a_non_finite_command_ends_the_run_in_one_line_naming_the_law(tmp_path, mode):
    (tmp_path / "inf_law.py").write_text(LAW.format(
        parameters="{}", params="np.zeros(1)", signature="STEP",
        body="    out[0] = np.inf if t > 0.005 else 0.0\n    out[1] = 0.0"))
    (tmp_path / "p.yaml").write_text("controller:\n  ros__parameters:\n    law: inf_law\n")
    done = subprocess.run(
        [sys.executable, "-m", "delayed_arm_sim.cli", "run", "--config", tmp_path / "p.yaml",
         "--duration", "0.01", *mode, "--out", tmp_path / "out", "--no-progress"],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": str(tmp_path)})
    assert done.returncode == 1
    assert re.search(r"^delayed-arm run: (plant|the control law) diverged at t = 0\.0052 s: "
                     r"non-finite command \(inf, 0\.0\) of the law inf_law$",
                     done.stderr, re.M), done.stderr


@pytest.mark.ros
def test_the_controller_node_runs_a_plug_in_with_its_live_parameters(h, tmp_path, monkeypatch):
    from rclpy.parameter import Parameter

    from adaptive_nn_controller.controller_node import ControllerNode

    name = a_law(tmp_path, monkeypatch)
    node = h.make(ControllerNode, {"law": name, f"{name}.gain": 2.0})
    assert node.law.law.name == name and list(node.law.params) == [2.0]
    assert node.get_parameter(f"{name}.gain").value == 2.0
    assert node.set_parameters([Parameter(f"{name}.gain", value=5.0)])[0].successful
    assert list(node.law.params) == [5.0]
    refusal = node.set_parameters([Parameter(f"{name}.gain", value=-1.0)])[0]
    assert not refusal.successful and refusal.reason.startswith(f"{name}.gain: must be > 0")


def test_the_live_series_carries_every_diagnostic_of_the_law():
    from delayed_arm_sim.interface.cdr import JointStateEncoder
    from delayed_arm_sim.interface.topics import DIAGNOSTICS, JOINT_NAMES, JOINT_STATES
    from delayed_arm_sim.viewer.scene import ArmGeometry, ViewState, series

    view = ViewState(ArmGeometry.from_config(configs()[0]))
    view.update(JOINT_STATES, JointStateEncoder(JOINT_NAMES).encode(
        1000, (0.1, 0.2), (0.0, 0.0), (0.0, 0.0)), 1000)
    view.update(DIAGNOSTICS, JointStateEncoder(("s.joint1", "s.joint2"), velocity=False,
                                               effort=False).encode(1000, (0.5, -0.25)), 1000)
    out = series(view.sample())
    assert out["diagnostics"] == {"s.joint1": 0.5, "s.joint2": -0.25}
    assert "W1_norm" not in out
