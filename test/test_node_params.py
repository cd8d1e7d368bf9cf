"""Bad parameter values through ROS: refused at start with one line naming the parameter.

In-process, each node's constructor raises ``ParameterError`` for a bad ROS
override; as an executable (``python -m ...``), ``main`` exits 2 with that one
line on stderr and no traceback (docs/INTERFACES.md "Parameters", issues 2 and 3).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from adaptive_nn_controller.controller_node import ControllerNode
from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim.nodes.plant_node import PlantNode
from reference_gen.reference_node import ReferenceNode


REPO = Path(__file__).resolve().parents[1]

BAD = [
    # node, parameter, value
    (PlantNode, "link_mass", [-1.0, 0.7]),
    (PlantNode, "link_length", [0.36]),
    (PlantNode, "link_inertia", [0.05612, 0.0]),
    (PlantNode, "initial_position", [math.nan, 0.0]),
    (PlantNode, "gravity", "9.81"),
    (PlantNode, "gravity", math.inf),
    (PlantNode, "control_period", -1.0),
    (PlantNode, "control_period", 0.0),
    (PlantNode, "delay.max", -1.0),
    (PlantNode, "delay.amplitude", [1.5, 0.7, 0.1]),
    (PlantNode, "delay_term", "sometimes"),
    (PlantNode, "disturbance.phase", "zero"),
    (PlantNode, "lockstep", "yes"),
    (PlantNode, "substeps", 0),
    (PlantNode, "substeps", 2.5),
    (PlantNode, "clock_rate", -1000.0),
    (PlantNode, "command_timeout_limit", 0.5),  # below command_timeout (2.0)
    (ReferenceNode, "control_period", -1.0),
    (ReferenceNode, "amplitude", [1.5]),
    (ReferenceNode, "frequency", ["1.0", "1.0"]),
    (ReferenceNode, "preview_points", 0),
    (ReferenceNode, "lookahead", 0.0),
    (ControllerNode, "control_period", -1.0),
    (ControllerNode, "nn.nodes", 0),
    (ControllerNode, "nn.nodes", 2.5),
    (ControllerNode, "nn.width", -2.0),
    (ControllerNode, "nn.enabled", "yes"),
    (ControllerNode, "nn.center_max", -3.0),  # below nn.center_min (-2.0)
    (ControllerNode, "k1", [19.0, 19.0, 19.0]),
    (ControllerNode, "k2", [37.0, -37.0]),
    (ControllerNode, "eta", [0.0, 0.02]),
    (ControllerNode, "rho", 0.0),
    (ControllerNode, "beta", "ten"),
    (ControllerNode, "gamma", [0.5, math.nan]),
    (ControllerNode, "filter.c", 0.0),
    (ControllerNode, "singularity_tolerance", -0.1),
    (ControllerNode, "expected_recorders", -1),
    (ReferenceNode, "use_sim_time", 1),  # rclpy's own, which rclpy takes with a log line
]


@pytest.fixture(scope="module")
def h(module_h):
    return module_h


@pytest.mark.ros
@pytest.mark.parametrize(
    "node_class, name, value", BAD, ids=[f"{n.NODE_NAME}-{p}={v!r}" for n, p, v in BAD]
)
def test_constructor_refuses_a_bad_override_naming_it(h, node_class, name, value):
    with pytest.raises(ParameterError) as caught:
        h.make(node_class, {name: value})
    text = str(caught.value)
    assert "\n" not in text
    assert text.startswith(f"{name}: "), text


@pytest.mark.ros
@pytest.mark.parametrize("node_class", [PlantNode, ReferenceNode, ControllerNode])
def test_the_defaults_are_accepted(h, node_class):
    node = h.make(node_class)
    assert node.get_name() == node_class.NODE_NAME


@pytest.mark.ros
def test_good_overrides_reach_the_config(h):
    plant = h.make(
        PlantNode, {"link_mass": [2.0, 1.0], "gravity": 9, "delay.max": 0.5, "lockstep": False}
    )
    assert plant.config.link_mass == (2.0, 1.0)
    assert plant.config.gravity == 9.0 and plant.config.delay_max == 0.5
    assert plant.config.lockstep is False
    ctrl = h.make(ControllerNode, {"k1": [10, 12], "nn.nodes": 7, "nn.enabled": False})
    assert ctrl.config.k1 == (10.0, 12.0)
    assert ctrl.config.nn_nodes == 7 and ctrl.config.nn_enabled is False
    ref = h.make(ReferenceNode, {"control_period": 0.0005, "preview_points": 3})
    assert ref.config.control_period_ns == 500_000 and ref.config.preview_points == 3


EXECUTABLES = [
    ("delayed_arm_sim.nodes.plant_node", "plant", "link_mass", "[-1.0, 0.7]"),
    ("delayed_arm_sim.nodes.plant_node", "plant", "gravity", "abc"),
    ("reference_gen.reference_node", "reference", "control_period", "-1.0"),
    ("adaptive_nn_controller.controller_node", "controller", "nn.nodes", "0"),
    ("adaptive_nn_controller.controller_node", "controller", "k1", "[19.0, 19.0, 19.0]"),
    # issue 13: overflowing values, and parameters the node does not have
    ("delayed_arm_sim.nodes.plant_node", "plant", "control_period", "1e300"),
    ("reference_gen.reference_node", "reference", "lookahead", "1e300"),
    ("delayed_arm_sim.nodes.plant_node", "plant", "bogus", "1"),
    ("adaptive_nn_controller.controller_node", "controller", "k4", "[1.0, 1.0]"),
    ("delayed_arm_sim.nodes.recorder_node", "recorder", "outptu", "x"),
    ("delayed_arm_sim.nodes.player_node", "player", "rat", "2.0"),
]


@pytest.mark.processes
def test_executables_exit_2_with_one_line_naming_the_parameter():
    env = dict(os.environ)  # ROS_DOMAIN_ID and LOCALHOST from conftest
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    procs = [
        (
            module,
            node,
            name,
            subprocess.Popen(
                [sys.executable, "-m", module, "--ros-args", "-p", f"{name}:={value}"],
                cwd=REPO,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            ),
        )
        for module, node, name, value in EXECUTABLES
    ]
    for module, node, name, proc in procs:
        try:
            out, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            pytest.fail(f"{module} did not exit within 20 s on a bad {name}")
        lines = [line for line in err.splitlines() if line.strip()]
        assert proc.returncode == 2, (module, proc.returncode, err)
        assert "Traceback" not in err, err
        assert len(lines) == 1, err
        assert lines[0].startswith(f"{node}: bad parameter: {name}: "), lines[0]
        assert out == ""


@pytest.mark.processes
@pytest.mark.parametrize(
    "content",
    [
        "plant:\n  ros__parameters:\n    delay_term: caf\xe9\n".encode("latin-1"),
        b"a: &a [1.0, 0.7]\nplant:\n  ros__parameters:\n    link_mass: *a\n",
        b"plant:\n  ros__parameters:\n    gravity: 9.81\n    gravity: 1.0\n",
    ],
    ids=["not-utf8", "alias", "duplicate-key"],
)
def test_an_executable_refuses_a_bad_file_in_one_line(tmp_path, content):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "delayed_arm_sim.nodes.plant_node",
            "--ros-args",
            "--params-file",
            str(path),
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=30,
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"plant: bad parameter: {path}: "), lines


# ------------------------------------------------ the overrides, through rclpy's public API


@pytest.mark.ros
def test_a_node_reads_its_file_and_its_overrides_and_skips_anothers_key(tmp_path):
    """The values rcl resolved from --params-file, with the constructor's
    overrides over them; a /** key of another loop node is skipped (and not
    declared); each parameter is declared with its own descriptor."""
    import rclpy

    path = tmp_path / "p.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    duration: 3.0\n"
        "plant:\n  ros__parameters:\n    gravity: 5.0\n    substeps: 2\n"
    )
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(path)], context=context)
    nodes = []
    try:
        plant = PlantNode(context=context, parameter_overrides=[Parameter("substeps", value=4)])
        nodes.append(plant)
        assert (plant.config.gravity, plant.config.substeps, plant.config.duration) == (5.0, 4, 3.0)
        gravity = plant.describe_parameter("gravity")
        assert gravity.read_only and gravity.description == "g in G(q), eq. (68) [m/s^2]"
        ctrl = ControllerNode(context=context)
        nodes.append(ctrl)
        assert not ctrl.has_parameter("duration") and ctrl.has_parameter("k3")
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_a_relay_is_configured_from_the_section_of_its_name(h):
    from delayed_arm_sim.nodes.delay_node import DelayNode

    relay = h.add(
        DelayNode(
            "command_delay",
            context=h.context,
            parameter_overrides=[Parameter("model", value="constant")],
        )
    )
    assert (relay.config.initial, relay.config.model) == ("zero", "constant")
    with pytest.raises(ParameterError, match=r"^jitter\.max: must be at least jitter\.min"):
        DelayNode(
            "feedback_delay",
            context=h.context,
            parameter_overrides=[Parameter("jitter.min", value=0.002)],
        )


def test_a_wrong_type_for_rclpys_own_parameter_is_refused_before_rclpy_starts(tmp_path):
    from delayed_arm_sim.ros.parameters import ros_arguments

    with pytest.raises(ParameterError, match=r"^use_sim_time: must be true or false, got 1$"):
        ros_arguments(["plant", "--ros-args", "-p", "use_sim_time:=1"], "plant", str(tmp_path))
