"""Parameter loading and validation (delayed_arm_sim.core.params).

Every refusal must be a ParameterError whose text is ONE line and names the
parameter (or the file).  The cases are the ones issues 2 and 3 list: unknown
keys, wrong types (a string or a bool for a number), wrong lengths,
non-positive masses/lengths/inertias/period/gains/filter constants, negative
ϑ_max, NaN and infinity, a non-integer node count, bad and missing files.
"""

import math
import re
from pathlib import Path

import pytest

from delayed_arm_sim.core import params
from delayed_arm_sim.core.params import (
    CONFIGS,
    ParameterError,
    add_parameters,
    experiment_configs,
    load_parameter_file,
    load_table,
    node_parameters,
    parameter_tree,
    transport_delay_configs,
)
from params_helpers import parameter_table

PAPER_YAML = Path(__file__).resolve().parents[1] / "config" / "paper.yaml"


def configs(**sections):
    """(plant, reference, controller) configs with the given ros__parameters per section;
    pass the shared section as shared={...}."""
    overrides = {
        ("/**" if name == "shared" else name): {"ros__parameters": body}
        for name, body in sections.items()
    }
    return experiment_configs(parameter_tree(overrides))


def assert_one_line_naming(exc, name):
    text = str(exc)
    assert "\n" not in text, text
    assert re.search(rf"(?<!\w){re.escape(name)}(?![\w])", text), (name, text)


def refused(name, **sections):
    with pytest.raises(ParameterError) as info:
        configs(**sections)
    assert_one_line_naming(info.value, name)
    return str(info.value)


# ------------------------------------------------------------------ accepted


def test_defaults_are_the_paper():
    plant, reference, controller = configs()
    assert plant.control_period_ns == reference.control_period_ns == 200_000
    assert controller.control_period_ns == 200_000
    assert plant.link_mass == (1.0, 0.7) and plant.link_length == (0.36, 0.32)
    assert plant.link_com == (0.18, 0.16) and plant.link_inertia == (0.05612, 0.01978)
    assert plant.delay_term is True and plant.delay_max == 1.5
    assert plant.effort_limit == (0.0, 0.0) and plant.substeps == 1
    assert reference.signal.amplitude == (1.5, 1.5)
    assert reference.signal.phase == (0.0, math.pi / 2)
    assert (controller.k1, controller.k2, controller.k3) == (
        (19.0, 19.0),
        (37.0, 37.0),
        (37.0, 37.0),
    )
    assert controller.eta == (0.01, 0.02) and controller.rho == 0.02
    assert controller.sigma == (0.005, 0.001) and controller.beta == 10.0
    assert controller.gamma == (0.5, 0.3)
    assert (controller.filter_a, controller.filter_omega, controller.filter_c) == (
        0.001,
        0.001,
        0.001,
    )
    assert (
        controller.nn_nodes,
        controller.nn_center_min,
        controller.nn_center_max,
        controller.nn_width,
        controller.nn_enabled,
    ) == (20, -2.0, 2.0, 2.0, True)
    assert controller.singularity_tolerance == 0.0


@pytest.mark.skipif(not PAPER_YAML.exists(), reason="config/paper.yaml not written yet")
def test_paper_yaml_loads_and_validates():
    plant, reference, controller = experiment_configs(load_parameter_file(PAPER_YAML))
    assert (plant, reference, controller) == configs()


def test_valid_overrides_are_taken():
    plant, _, controller = configs(
        shared={"control_period": 0.0004},
        plant={
            "delay": {"max": 0.0},
            "effort_limit": [0.0, 5.0],
            "link_mass": [2, 0.5],
            "delay_term": "none",
            "substeps": 4,
        },
        controller={"nn": {"nodes": 3, "enabled": False}, "eta": [0.5, 0.25]},
    )
    assert plant.control_period_ns == controller.control_period_ns == 400_000
    assert plant.delay_max == 0.0 and plant.effort_limit == (0.0, 5.0)
    assert plant.link_mass == (2.0, 0.5) and plant.delay_term is False
    assert plant.substeps == 4
    assert controller.nn_nodes == 3 and controller.nn_enabled is False
    assert controller.eta == (0.5, 0.25)


# ------------------------------------------------------------------ refused

REFUSED = [
    # unknown keys and sections
    ("link_masss", {"plant": {"link_masss": [1.0, 0.7]}}),
    ("nn.nodez", {"controller": {"nn": {"nodez": 20}}}),
    ("delay.maximum", {"plant": {"delay": {"maximum": 1.5}}}),
    ("k4", {"controller": {"k4": [1.0, 1.0]}}),
    ("plnt", {"plnt": {"gravity": 9.81}}),
    ("bogus", {"shared": {"bogus": 1.0}}),
    # wrong types: a string or a bool where a number belongs, a number for a bool
    ("gravity", {"plant": {"gravity": "9.81"}}),
    ("link_mass", {"plant": {"link_mass": ["1.0", 0.7]}}),
    ("beta", {"controller": {"beta": True}}),
    ("rho", {"controller": {"rho": "0.02"}}),
    ("k1", {"controller": {"k1": [19.0, False]}}),
    ("control_period", {"shared": {"control_period": "0.0002"}}),
    ("lockstep", {"plant": {"lockstep": "yes"}}),
    ("nn.enabled", {"controller": {"nn": {"enabled": 1}}}),
    ("delay_term", {"plant": {"delay_term": "sometimes"}}),
    ("delay", {"plant": {"delay": 1.5}}),
    ("filter", {"controller": {"filter": 0.001}}),
    ("substeps", {"plant": {"substeps": 1.5}}),
    # wrong lengths
    ("link_mass", {"plant": {"link_mass": [1.0]}}),
    ("link_length", {"plant": {"link_length": 0.36}}),
    ("k1", {"controller": {"k1": [19.0, 19.0, 19.0]}}),
    ("amplitude", {"reference": {"amplitude": [1.5]}}),
    ("disturbance.offset", {"plant": {"disturbance": {"offset": [1.5, 0.5, 0.0]}}}),
    # non-positive masses, lengths, centres of mass, inertias, period
    ("link_mass", {"plant": {"link_mass": [0.0, 0.7]}}),
    ("link_mass", {"plant": {"link_mass": [1.0, -0.7]}}),
    ("link_length", {"plant": {"link_length": [0.0, 0.32]}}),
    ("link_com", {"plant": {"link_com": [0.18, -0.16]}}),
    ("link_inertia", {"plant": {"link_inertia": [0.05612, 0.0]}}),
    ("control_period", {"shared": {"control_period": 0.0}}),
    ("control_period", {"shared": {"control_period": -0.0002}}),
    ("control_period", {"shared": {"control_period": 1.5e-10}}),  # not a whole ns
    ("control_period", {"plant": {"control_period": 0.0004}}),  # nodes disagree
    ("max_speed", {"plant": {"max_speed": 0.0}}),
    ("substeps", {"plant": {"substeps": 0}}),
    # negative delay
    ("delay.max", {"plant": {"delay": {"max": -0.1}}}),
    ("effort_limit", {"plant": {"effort_limit": [-1.0, 0.0]}}),
    # gains
    ("eta", {"controller": {"eta": [0.0, 0.02]}}),
    ("eta", {"controller": {"eta": [0.01, -0.02]}}),
    ("k1", {"controller": {"k1": [0.0, 19.0]}}),
    ("k2", {"controller": {"k2": [37.0, -1.0]}}),
    ("k3", {"controller": {"k3": [0.0, 0.0]}}),
    ("rho", {"controller": {"rho": 0.0}}),
    ("beta", {"controller": {"beta": 0.0}}),
    ("gamma", {"controller": {"gamma": [0.5, 0.0]}}),
    ("sigma", {"controller": {"sigma": [-0.005, 0.001]}}),
    ("singularity_tolerance", {"controller": {"singularity_tolerance": -1e-9}}),
    # filter constants <= 0
    ("filter.a", {"controller": {"filter": {"a": 0.0}}}),
    ("filter.omega", {"controller": {"filter": {"omega": -0.001}}}),
    ("filter.c", {"controller": {"filter": {"c": 0.0}}}),
    # network
    ("nn.nodes", {"controller": {"nn": {"nodes": 20.5}}}),
    ("nn.nodes", {"controller": {"nn": {"nodes": 20.0}}}),
    ("nn.nodes", {"controller": {"nn": {"nodes": "20"}}}),
    ("nn.nodes", {"controller": {"nn": {"nodes": True}}}),
    ("nn.nodes", {"controller": {"nn": {"nodes": 0}}}),
    ("nn.width", {"controller": {"nn": {"width": 0.0}}}),
    ("nn.center_max", {"controller": {"nn": {"center_min": 2.0, "center_max": -2.0}}}),
    # non-finite values given from Python
    ("gravity", {"plant": {"gravity": math.nan}}),
    ("link_inertia", {"plant": {"link_inertia": [math.inf, 0.01978]}}),
    ("frequency", {"reference": {"frequency": [1.0, -math.inf]}}),
    # reference
    ("preview_points", {"reference": {"preview_points": 0}}),
    ("lookahead", {"reference": {"lookahead": 0.0}}),
]


@pytest.mark.parametrize(
    "name, sections", REFUSED, ids=[f"{n}-{i}" for i, (n, _) in enumerate(REFUSED)]
)
def test_refused_in_one_line_naming_the_parameter(name, sections):
    refused(name, **sections)


def test_a_bool_is_not_a_number_even_in_python():
    # True == 1 in Python; a YAML `true` for a gain is still a mistake
    refused("gravity", plant={"gravity": True})
    refused("eta", controller={"eta": [True, 0.02]})


# ------------------------------------------------------------------ YAML files


@pytest.mark.parametrize(
    "name, snippet",
    [
        ("gravity", "plant:\n  ros__parameters:\n    gravity: .nan\n"),
        ("link_mass", "plant:\n  ros__parameters:\n    link_mass: [.inf, 0.7]\n"),
        ("rho", "controller:\n  ros__parameters:\n    rho: -.inf\n"),
        ("filter.c", "controller:\n  ros__parameters:\n    filter:\n      c: .NaN\n"),
        ("delay.max", "plant:\n  ros__parameters:\n    delay:\n      max: .inf\n"),
        ("control_period", "/**:\n  ros__parameters:\n    control_period: .nan\n"),
    ],
)
def test_yaml_nan_and_inf_refused(tmp_path, name, snippet):
    path = tmp_path / "params.yaml"
    path.write_text(snippet)
    with pytest.raises(ParameterError) as info:
        experiment_configs(load_parameter_file(path))
    assert_one_line_naming(info.value, name)


def test_yaml_unknown_key_names_the_file_and_the_key(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("plant:\n  ros__parameters:\n    link_masss: [1.0, 0.7]\n")
    with pytest.raises(ParameterError) as info:
        load_parameter_file(path)
    assert_one_line_naming(info.value, "link_masss")
    assert str(path) in str(info.value)


def assert_one_line_naming_the_file(path):
    with pytest.raises(ParameterError) as info:
        load_parameter_file(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message


@pytest.mark.parametrize(
    "text",
    [
        "plant:\n  ros__parameters:\n    link_mass: [1.0, 0.7\n",  # unclosed list
        "plant: {ros__parameters: {gravity: 9.81}\n",  # unclosed mapping
        "plant:\n\tros__parameters: {}\n",  # tab indentation
        "- plant\n- reference\n",  # not a mapping
        "plant: 3\n",  # no ros__parameters
    ],
)
def test_bad_yaml_file_is_one_line_naming_the_file(tmp_path, text):
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    assert_one_line_naming_the_file(path)


def test_missing_file_is_one_line_naming_the_file(tmp_path):
    path = tmp_path / "nowhere" / "params.yaml"
    assert_one_line_naming_the_file(path)


def test_empty_file_is_the_defaults(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("# nothing\n")
    assert experiment_configs(load_parameter_file(path)) == configs()


# ------------------------------------------------ checks added after review


def _write(tmp_path, text):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    return path


def test_scientific_floats_read_as_rcl_reads_them(tmp_path):
    # YAML 1.1 (PyYAML) reads 2e-4 as a string; rcl reads it as a double
    tree = load_parameter_file(
        _write(
            tmp_path,
            "/**: {ros__parameters: {control_period: 2e-4}}\n"
            "plant: {ros__parameters: {delay: {max: 1.5E0}, gravity: -9.81e+0}}\n",
        )
    )
    assert tree["/**"]["control_period"] == 0.0002
    assert tree["plant"]["delay"]["max"] == 1.5
    assert tree["plant"]["gravity"] == -9.81


def test_a_lookahead_inside_one_clock_period_is_refused():
    # /clock at 10 Hz is every 0.1 s; the reference only publishes 0.05 s past /clock
    tree = parameter_tree({"plant": {"ros__parameters": {"clock_rate": 10.0}}})
    with pytest.raises(ParameterError) as err:
        experiment_configs(tree)
    assert "reference.lookahead" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "section, override, name",
    [
        ("plant", {"delay": {"max": 1.0e9}}, "delay.max"),  # 5e12 samples of history
        ("controller", {"nn": {"nodes": 100_000_000}}, "nn.nodes"),
    ],
)
def test_sizes_that_would_exhaust_memory_are_refused(section, override, name):
    tree = parameter_tree({section: {"ros__parameters": override}})
    with pytest.raises(ParameterError) as err:
        experiment_configs(tree)
    assert name in str(err.value)


# ------------------------------------------------ issue 13: bad input, one line


@pytest.mark.parametrize(
    "name, sections",
    [
        ("control_period", {"shared": {"control_period": 1e300}}),
        ("lookahead", {"reference": {"lookahead": 1e300}}),
        ("duration", {"plant": {"duration": 1e300}}),
        ("clock_rate", {"plant": {"clock_rate": 1e-300}}),
        ("command_timeout", {"plant": {"command_timeout": 1e300, "command_timeout_limit": 1e300}}),
        ("preview_points", {"reference": {"preview_points": 10**12}}),
    ],
)
def test_huge_values_are_refused_not_overflowed(name, sections):
    refused(name, **sections)


def test_a_file_that_is_not_utf8_is_one_line_naming_the_file(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes("plant:\n  ros__parameters:\n    delay_term: caf\xe9\n".encode("latin-1"))
    assert_one_line_naming_the_file(path)


def test_an_alias_bomb_is_refused_before_it_expands(tmp_path):
    lines = ["a0: &a0 [1.0, 0.7]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\nplant:\n  ros__parameters:\n    link_mass: *a9\n")
    with pytest.raises(ParameterError) as info:
        load_parameter_file(path)
    assert "alias" in str(info.value) and "\n" not in str(info.value)


def test_a_duplicate_key_is_refused_naming_it(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("plant:\n  ros__parameters:\n    gravity: 9.81\n    gravity: 1.0\n")
    with pytest.raises(ParameterError) as info:
        load_parameter_file(path)
    assert "duplicate key 'gravity'" in str(info.value) and "line 4" in str(info.value)


def test_whole_numbers_of_float_parameters_are_floats_in_the_tree():
    tree = parameter_tree(
        {
            "plant": {
                "ros__parameters": {"link_mass": [1, 0.7], "gravity": 9, "delay": {"max": 1}}
            },
            "/**": {"ros__parameters": {"control_period": 0}},
        }
    )
    assert tree["plant"]["link_mass"] == [1.0, 0.7]
    assert [type(v) for v in tree["plant"]["link_mass"]] == [float, float]
    assert type(tree["plant"]["gravity"]) is float and type(tree["plant"]["delay"]["max"]) is float
    assert type(tree["/**"]["control_period"]) is float
    assert type(tree["plant"]["substeps"]) is int  # an int parameter stays an int


# ------------------------------------------------ the table


def test_a_relay_takes_its_initial_value_from_its_own_section():
    """feedback_delay holds the sample of t_0, command_delay zero torque, and each
    is checked as its own section (its errors name it)."""
    on = {"ros__parameters": {"model": "constant", "delay": 0.001}}
    tree = parameter_tree({"feedback_delay": on, "command_delay": on})
    configs = transport_delay_configs(tree)
    assert {name: c.initial for name, c in configs.items()} == {
        "feedback_delay": "first",
        "command_delay": "zero",
    }
    bad = parameter_tree(
        {"command_delay": {"ros__parameters": {"jitter": {"min": 0.002, "max": 0.001}}}}
    )
    with pytest.raises(ParameterError, match=r"^command_delay\.jitter\.max: must be at least"):
        transport_delay_configs(bad)
    assert CONFIGS["feedback_delay"](node_parameters(bad, "feedback_delay")).initial == "first"


def test_a_law_table_extends_the_controller_section(monkeypatch):
    """A plug-in law's own table, in the package's form, under controller.<law>.*:
    read from a file, checked, in its config, its docs table."""
    for table in (params.SPECS, params.DEFAULTS):
        monkeypatch.setitem(table, "controller", table["controller"])
    law = load_table(
        "gains:\n  kp: {type: pair, default: [2.0, 3.0], bounds: '> 0', live: true, text: K}\n",
        "my_law",
    )
    add_parameters("controller", law["gains"], prefix="my_law.")
    _, _, controller = configs(controller={"my_law": {"kp": [4, 5]}})
    assert controller.my_law_kp == (4.0, 5.0)
    assert configs()[2].my_law_kp == (2.0, 3.0)
    assert "must be a list of 2 numbers > 0" in refused(
        "my_law.kp", controller={"my_law": {"kp": [0.0, 1.0]}}
    )
    assert "| `my_law.kp` | [2.0, 3.0] |  | each > 0 | live | K (project) |" in (
        parameter_table("controller")
    )


@pytest.mark.parametrize(
    "entry, words",
    [
        ({"type": "float"}, ["x.gain", "default"]),
        ({"type": "number", "default": 1.0}, ["x.gain: type", "float"]),
        ({"type": "float", "default": 1.0, "colour": "red"}, ["x.gain", "colour"]),
        ({"type": "float", "default": 1.0, "bounds": "< 2"}, ["x.gain: bounds", "'< 2'"]),
        ({"type": "float", "default": 0.0, "bounds": "> 0"}, ["x.gain: its default", "> 0"]),
        ({"type": "str", "default": "c", "choices": ["a", "b"]}, ["its default", "'a'"]),
        (1.0, ["x.gain", "mapping"]),
    ],
)
def test_a_bad_table_is_refused_in_one_line_naming_the_entry(entry, words):
    with pytest.raises(ParameterError) as info:
        load_table({"x": {"gain": entry}}, "law table")
    text = str(info.value)
    assert "\n" not in text and text.startswith("law table: ")
    for word in words:
        assert word in text, text
