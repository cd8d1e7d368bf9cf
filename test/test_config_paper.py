"""config/paper.yaml holds the paper's values (docs/MODEL.md) and every parameter."""

import math
from pathlib import Path

import pytest

from delayed_arm_sim.core.params import (
    DEFAULTS,
    flatten,
    load_parameter_file,
)

from params_helpers import defaults_file_text

PAPER_YAML = Path(__file__).resolve().parents[1] / "config" / "paper.yaml"


def _types(value):
    """The value's shape with each leaf replaced by its Python type."""
    if isinstance(value, dict):
        return {key: _types(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_types(item) for item in value]
    return type(value)


@pytest.fixture(scope="module")
def tree():
    return load_parameter_file(PAPER_YAML)


def test_loads_to_exactly_the_defaults(tree):
    assert tree == DEFAULTS
    # a ROS parameter's type is fixed by its default: 1 and 1.0 would differ
    assert _types(tree) == _types(DEFAULTS)


def test_the_file_is_its_header_and_the_tables_defaults():
    """Below its opening comments the file is generated from the parameter table
    (regenerate it with params.defaults_file_text() after a change of the table)."""
    text = PAPER_YAML.read_text(encoding="utf-8")
    body = text[text.index("\n/**:") + 1 :]
    header = text[: -len(body)].splitlines()
    assert all(line.startswith("#") or not line.strip() for line in header), header
    assert body == defaults_file_text()


def test_the_generated_file_is_commented_from_the_table():
    lines = defaults_file_text().splitlines()
    assert "    link_mass: [1.0, 0.7]               # m_a, m_b, eq. (67) [kg]" in lines
    assert any(
        line.startswith("    lockstep: true ") and line.endswith(" (project)") for line in lines
    )
    assert lines[lines.index("    nn:") + 1].startswith("      nodes: 20 ")


def test_every_parameter_is_written_out():
    import yaml

    raw = yaml.safe_load(PAPER_YAML.read_text())
    assert set(raw) == set(DEFAULTS)
    for section, body in raw.items():
        assert set(flatten(body["ros__parameters"])) == set(flatten(DEFAULTS[section]))


def test_values_against_model_md(tree):
    plant, reference, controller = tree["plant"], tree["reference"], tree["controller"]
    # docs/MODEL.md "Plant": m_a = 1, m_b = 0.7; L_a = 0.36, L_b = 0.32; L_c = L/2;
    # I_a = 56.12e-3, I_b = 19.78e-3; g = 9.81; q(0) = q̇(0) = 0
    assert plant["link_mass"] == [1.0, 0.7]
    assert plant["link_length"] == [0.36, 0.32]
    assert plant["link_com"] == [0.36 / 2, 0.32 / 2]
    assert plant["link_inertia"] == [0.05612, 0.01978] == [56.12e-3, 19.78e-3]
    assert plant["gravity"] == 9.81
    assert plant["initial_position"] == [0.0, 0.0] and plant["initial_velocity"] == [0.0, 0.0]
    # ϑ1 = 1.5 sin(0.8 t), ϑ2 = 0.7 cos(1.2 t) = 0.7 sin(1.2 t + π/2), ϑ_max = 1.5
    assert plant["delay"] == {
        "amplitude": [1.5, 0.7],
        "frequency": [0.8, 1.2],
        "phase": [0.0, math.pi / 2],
        "offset": [0.0, 0.0],
        "max": 1.5,
    }
    # p = [0.5 sin t + 1.5, 1.5 cos t + 0.5]
    assert plant["disturbance"] == {
        "amplitude": [0.5, 1.5],
        "frequency": [1.0, 1.0],
        "phase": [0.0, math.pi / 2],
        "offset": [1.5, 0.5],
    }
    assert plant["delay_term"] == "paper"
    # y_r = [1.5 sin t, 1.5 cos t]
    assert [reference[k] for k in ("amplitude", "frequency", "phase", "offset")] == [
        [1.5, 1.5],
        [1.0, 1.0],
        [0.0, math.pi / 2],
        [0.0, 0.0],
    ]
    # k1 = diag{19, 19}, k2 = k3 = diag{37, 37}, η = diag{0.01, 0.02}, ϱ = 0.02,
    # σ = [0.005, 0.001], β = 10, γ = [0.5, 0.3], a = ω = c = 0.001, l = 20
    assert controller["k1"] == [19.0, 19.0]
    assert controller["k2"] == controller["k3"] == [37.0, 37.0]
    assert controller["eta"] == [0.01, 0.02]
    assert controller["rho"] == 0.02
    assert controller["sigma"] == [0.005, 0.001]
    assert controller["beta"] == 10.0
    assert controller["gamma"] == [0.5, 0.3]
    assert controller["filter"] == {"a": 0.001, "omega": 0.001, "c": 0.001}
    assert controller["nn"] == {
        "nodes": 20,
        "center_min": -2.0,
        "center_max": 2.0,
        "width": 2.0,
        "enabled": True,
    }
    assert controller["singularity_tolerance"] == 0.0
    # T_s = 0.2 ms (docs/MODEL.md "Sampling")
    assert tree["/**"]["control_period"] == 0.0002


@pytest.mark.ros
def test_ros_reads_the_file_as_the_nodes_declare_it():
    """rcl's own parameter-file parser (what --params-file uses) gives every
    node the values and types of its defaults: shared keys included."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    kinds = {
        bool: Parameter.Type.BOOL,
        int: Parameter.Type.INTEGER,
        float: Parameter.Type.DOUBLE,
        str: Parameter.Type.STRING,
    }
    arrays = {float: Parameter.Type.DOUBLE_ARRAY, int: Parameter.Type.INTEGER_ARRAY}

    context = Context()
    rclpy.init(args=["--ros-args", "--params-file", str(PAPER_YAML)], context=context)
    try:
        for name in ("plant", "reference", "controller"):
            node = Node(name, context=context, automatically_declare_parameters_from_overrides=True)
            try:
                expected = {**flatten(DEFAULTS["/**"]), **flatten(DEFAULTS[name])}
                for key, value in expected.items():
                    parameter = node.get_parameter(key)
                    if isinstance(value, list):
                        assert parameter.type_ == arrays[type(value[0])], key
                        assert list(parameter.value) == value, key
                    else:
                        assert parameter.type_ == kinds[type(value)], key
                        assert parameter.value == value, key
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
