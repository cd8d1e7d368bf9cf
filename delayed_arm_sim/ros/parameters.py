"""A node's parameters from the table (``core.params``): declared, checked, live.

Every node is made with rclpy's ``automatically_declare_parameters_from_overrides``;
``declare_and_check`` takes the node's own (another loop node's key, which a
``/**`` section hands to every node, is skipped with a log line; any other is
refused), checks them all and declares each anew with its descriptor: text,
unit, bounds (as ``floating_point_range``/``integer_range`` where both are
set), ``read_only`` unless live, and dynamic typing, so that a wrong type
meets the project's one-line check.  A live parameter set at run time is
checked as at start, then handed to the node.  ``ros_arguments`` makes
``-p name:=value`` win over ``--params-file`` whatever their order (rcl would
let a file's node-specific entry win over the wildcard ``-p``).
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from delayed_arm_sim.core.param_yaml import ParameterError, load_yaml, read_text
from delayed_arm_sim.core.params import (
    CONFIGS,
    DELAY_NODES,
    NODE_NAMES,
    SPECS,
    Param,
    check,
    coerce,
    law_parameters,
    node_specs,
    spec_of,
    unflatten,
)

#: Parameters rclpy itself declares on every node.
RCLPY_OWN = frozenset({"use_sim_time", "start_type_description_service"})


def _plain(value):
    """rclpy array values (array.array, tuples) as lists, scalars as they are."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return list(value)


def descriptor(spec: Param, live: bool) -> ParameterDescriptor:
    """The ROS descriptor of one table entry (``live``: it may be set at run time)."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    extra = [f"{'each ' if spec.type == 'pair' else ''}{spec.bounds}"] if spec.bounds else []
    extra += [text for text in (" or ".join(spec.choices), spec.pattern[1]) if text]
    extra.append("live" if live else "read-only once started")
    d = ParameterDescriptor(
        name=spec.name,
        description=f"{spec.text}{unit}",
        additional_constraints="; ".join(extra),
        read_only=not live,
        dynamic_typing=True,
    )
    if spec.low is not None and spec.high is not None and spec.type == "float":
        d.floating_point_range = [
            FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high))
        ]
    elif spec.low is not None and spec.high is not None and spec.type == "int":
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high))]
    return d


def _given(node, specs: dict, section: str) -> dict:
    """{name: value} of the overrides ``node`` was made with that are its own
    (then undeclared, to be declared with their descriptors); ParameterError
    for one it does not have."""
    given = {}
    for name in node.list_parameters([], 0).names:
        if name in RCLPY_OWN or name.startswith("qos_overrides."):
            continue
        owners = [n for n in NODE_NAMES + DELAY_NODES if name in SPECS[n]]
        if name not in specs and not owners:
            raise ParameterError(f"{name}: unknown parameter of {section}")
        if name in specs:
            given[name] = coerce(specs[name], _plain(node.get_parameter(name).value))
        else:
            node.get_logger().info(f"parameter {name} is {owners[0]}'s, not {section}'s: ignored")
        node.undeclare_parameter(name)
    return given


def declare_and_check(node, section: str, on_live=None):
    """Declare ``section``'s parameters on ``node``, check them, return its config.

    ``on_live(config)`` is called with the new checked config whenever a live
    parameter is set at run time (without it, every parameter is read-only).
    Raises ``ParameterError`` (one line) for a bad value.
    """
    law_parameters(
        section, {n: _plain(node.get_parameter(n).value) for n in node.list_parameters([], 0).names}
    )
    specs = {key: spec for key, spec in node_specs(section).items() if not spec.ros}
    for spec in node_specs(section).values():  # rclpy's own (it only logs a wrong type)
        if spec.ros and node.has_parameter(spec.name):
            check(spec, node.get_parameter(spec.name).value)
    flat = {key: coerce(spec, spec.default) for key, spec in specs.items()}
    flat.update(_given(node, specs, section))
    config = CONFIGS[section](unflatten(flat))  # every value checked first
    for key, spec in specs.items():
        live = spec.live and on_live is not None
        node.declare_parameter(key, flat[key], descriptor(spec, live), ignore_override=True)
    if on_live is not None:
        _watch_live(node, section, specs, on_live)
    return config


def _watch_live(node, section: str, specs: dict, on_live) -> None:
    pending = []

    def on_set(parameters):
        flat = {key: _plain(node.get_parameter(key).value) for key in specs}
        for parameter in parameters:
            if parameter.name in specs:
                flat[parameter.name] = coerce(specs[parameter.name], _plain(parameter.value))
        try:
            config = CONFIGS[section](unflatten(flat))
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        pending[:] = [config]
        return SetParametersResult(successful=True)

    def after_set(parameters):
        if pending and any(p.name in specs for p in parameters):
            on_live(pending.pop())

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)


# ---------------------------------------------------------------- the command line


def _floats(value):
    """``value`` with every list that mixes whole and decimal numbers as floats
    (rcl refuses a mixed list)."""
    if isinstance(value, dict):
        return {k: _floats(v) for k, v in value.items()}
    if isinstance(value, list) and {type(v) for v in value} == {int, float}:
        return [float(v) for v in value]
    return value


def ros_arguments(argv, node_name: str, scratch_dir: str) -> tuple[list, list[Parameter]]:
    """``argv`` as rcl should read it, and its ``-p [node:]name:=value``
    (``--param``) that address ``node_name``, later ones winning, as the
    Parameters the node's constructor takes (so they win over any file).

    Each ``--params-file`` is checked by the project's loader first (one line
    for a file that is not UTF-8 or not YAML, or holds aliases or duplicate
    keys), and mixed int/float lists, in a file or a ``-p`` value, are written
    as floats (a copy of the file in ``scratch_dir``).  The ``-p`` values read
    as YAML, as rcl reads them.
    """
    out, values, in_ros, i = list(argv), {}, False, 0
    while i < len(out):
        flag = out[i]
        if flag in ("--ros-args", "--"):
            in_ros = flag == "--ros-args"
        elif in_ros and flag == "--params-file" and i + 1 < len(out):
            i += 1
            data = load_yaml(read_text(out[i]), out[i])
            if repr(_floats(data)) != repr(data):
                out[i] = os.path.join(scratch_dir, f"params-{i}.yaml")
                Path(out[i]).write_text(yaml.safe_dump(_floats(data)), encoding="utf-8")
        elif in_ros and flag in ("-p", "--param") and i + 1 < len(out):
            i += 1
            key, sep, text = out[i].partition(":=")
            value = load_yaml(text, f"-p {key}") if sep else None
            if repr(_floats(value)) != repr(value):
                value = _floats(value)
                out[i] = f"{key}:={yaml.safe_dump(value, default_flow_style=True).strip()}"
            target, _, name = key.rpartition(":")
            if sep and target in ("", node_name, "/" + node_name):
                values[name] = (text, value)
        i += 1
    overrides = []
    for name, (text, value) in values.items():
        try:
            spec = spec_of(name, node_name if node_name in SPECS else None)
            if spec is not None and spec.ros:  # checked before rclpy logs a wrong type
                check(spec, value)
            overrides.append(Parameter(name, value=coerce(spec, value)))
        except TypeError:
            raise ParameterError(
                f"{name}: a list must hold values of one type (numbers as floats), got {text}"
            ) from None
    return out, overrides
