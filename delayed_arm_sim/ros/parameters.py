"""A node's parameters from the schema (``core.params.SCHEMA``): declared, checked, live.

- Each parameter is declared with its own ``ParameterDescriptor``: its name,
  a description with unit and bounds, ``floating_point_range`` or
  ``integer_range`` where a bound pair applies, and ``read_only`` unless the
  schema marks it live.  Dynamic typing lets a wrong type reach the project's
  own check (one line naming the parameter) instead of rclpy's exception.
- The values a node starts with are checked before anything is declared; an
  override the node does not have is refused (a key of another node of the
  loop, which a ``/**`` section hands to every node, is skipped with a log line).
- At run time a read-only parameter refuses ``set_parameters`` (rclpy gives the
  reason); a live one is checked like at start and then handed to the node.
- ``-p name:=value`` on the command line wins over ``--params-file``, whatever
  their order (``command_line_overrides``): rcl would let a file's
  node-specific entry win over the wildcard ``-p``.
"""

from __future__ import annotations

import dataclasses
import sys

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from delayed_arm_sim.core.params import (
    CONFIGS,
    NODE_NAMES,
    SPECS,
    Param,
    ParameterError,
    coerce,
    load_yaml,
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


def descriptor(spec: Param) -> ParameterDescriptor:
    """The ROS descriptor of one schema entry."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    bounds = spec.bounds_text()
    extra = []
    if bounds:
        extra.append(f"{'each ' if spec.kind == 'pair' else ''}{bounds}")
    if spec.choices:
        extra.append(" or ".join(spec.choices))
    if spec.pattern_text:
        extra.append(spec.pattern_text)
    extra.append("live" if spec.live else "read-only once started")
    d = ParameterDescriptor(
        name=spec.name,
        description=f"{spec.description}{unit}",
        additional_constraints="; ".join(extra),
        read_only=not spec.live,
        dynamic_typing=True,
    )
    if spec.low is not None or spec.positive:
        low = 0.0 if spec.positive else spec.low
        if spec.high is not None and spec.kind == "float":
            d.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(spec.high), step=0.0)
            ]
        elif spec.high is not None and spec.kind == "int":
            d.integer_range = [IntegerRange(from_value=int(low), to_value=int(spec.high), step=0)]
    return d


def _tolerated(name: str, own: dict) -> bool:
    return name in own or name in RCLPY_OWN or name.startswith("qos_overrides.")


def refuse_unknown(node, own: dict, node_name: str) -> None:
    """ParameterError for an override ``node`` does not have; a key of another
    loop node (a ``/**`` section gives it to every node) is skipped, with a log line."""
    for name in sorted(node._parameter_overrides):
        if _tolerated(name, own) or name in SPECS["/**"]:
            continue
        owners = [n for n in NODE_NAMES if name in SPECS[n]]
        if owners:
            node.get_logger().info(
                f"parameter {name} is {owners[0]}'s, not {node_name}'s: ignored here"
            )
            continue
        raise ParameterError(f"{name}: unknown parameter of {node_name}")


def declare_and_check(node, name: str, on_live=None):
    """Declare ``name``'s parameters on ``node``, check them, return its config.

    ``on_live(config)`` is called with the new checked config whenever a live
    parameter is set at run time (without it, every parameter is read-only).
    Raises ``ParameterError`` (one line) for a bad value.
    """
    specs = {key: spec for key, spec in node_specs(name).items() if not spec.ros}
    refuse_unknown(node, specs, name)
    overrides = node._parameter_overrides
    flat = {}
    for key, spec in specs.items():
        given = overrides[key].value if key in overrides else spec.default
        flat[key] = coerce(spec, _plain(given))
    config = CONFIGS[name](unflatten(flat))  # every value checked first
    for key, spec in specs.items():
        if on_live is None and spec.live:
            spec = dataclasses.replace(spec, live=False)
        node.declare_parameter(key, flat[key], descriptor(spec), ignore_override=True)
    if on_live is not None:
        _watch_live(node, name, specs, on_live)
    return config


def _watch_live(node, name: str, specs: dict, on_live) -> None:
    pending = []

    def on_set(parameters):
        flat = {key: _plain(node.get_parameter(key).value) for key in specs}
        for parameter in parameters:
            if parameter.name in specs:
                flat[parameter.name] = coerce(specs[parameter.name], _plain(parameter.value))
        try:
            config = CONFIGS[name](unflatten(flat))
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        pending[:] = [config]
        return SetParametersResult(successful=True)

    def after_set(parameters):
        if pending and any(p.name in specs for p in parameters):
            on_live(pending.pop())

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)


# ---------------------------------------------------------------- -p overrides


def command_line_overrides(argv, node_name: str) -> list[Parameter]:
    """The ``-p [node:]name:=value`` (``--param``) of ``argv``'s ``--ros-args``
    sections that address ``node_name``, later ones winning, as Parameters;
    the values read as YAML, as rcl reads them."""
    values: dict = {}
    in_ros = False
    args = list(argv or [])
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-p", "--param") and i + 1 < len(args):
            i += 1
            key, sep, text = args[i].partition(":=")
            if sep:
                target, _, key = key.rpartition(":")
                if target in ("", node_name, "/" + node_name):
                    values[key] = text
        i += 1
    out = []
    for key, text in values.items():
        value = coerce(
            spec_of(key, node_name if node_name in SPECS else None), load_yaml(text, f"-p {key}")
        )
        try:
            out.append(Parameter(key, value=value))
        except TypeError:
            raise ParameterError(
                f"{key}: a list must hold values of one type (numbers as floats), got {text}"
            ) from None
    return out


def node_arguments(args=None) -> list:
    """The argv rclpy.init reads (``args``, or the process's)."""
    return list(sys.argv if args is None else args)


def _floats(value):
    """``value`` with every list that mixes whole and decimal numbers as floats
    (rcl refuses a mixed list); None if nothing had to change."""
    if isinstance(value, dict):
        changed = {k: _floats(v) for k, v in value.items()}
        if all(v is None for v in changed.values()):
            return None
        return {k: value[k] if changed[k] is None else changed[k] for k in value}
    if isinstance(value, list):
        numbers = [v for v in value if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if (
            len(numbers) == len(value)
            and any(isinstance(v, float) for v in numbers)
            and any(isinstance(v, int) for v in numbers)
        ):
            return [float(v) for v in value]
    return None


def _read_text(path: str) -> str:
    try:
        with open(path, "rb") as handle:
            raw = handle.read()
    except OSError:
        raise ParameterError(f"{path}: cannot read parameter file") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def prepare_arguments(argv, scratch_dir: str) -> list:
    """``argv`` as rcl should read it: each ``--params-file`` checked by the
    project's loader first (one line for a file that is not UTF-8 or not YAML,
    or holds aliases or duplicate keys), and mixed int/float lists, in a file
    or a ``-p`` value, written as floats (a copy of the file in ``scratch_dir``)."""
    import os

    import yaml

    out = list(argv)
    in_ros = False
    for i, arg in enumerate(out):
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file" and i + 1 < len(out):
            data = load_yaml(_read_text(out[i + 1]), out[i + 1])
            fixed = _floats(data)
            if fixed is not None:
                copy_path = os.path.join(scratch_dir, f"params-{i}.yaml")
                with open(copy_path, "w", encoding="utf-8") as handle:
                    yaml.safe_dump(fixed, handle)
                out[i + 1] = copy_path
        elif in_ros and arg in ("-p", "--param") and i + 1 < len(out):
            key, sep, text = out[i + 1].partition(":=")
            if sep:
                fixed = _floats(load_yaml(text, f"-p {key}"))
                if fixed is not None:
                    out[i + 1] = f"{key}:={yaml.safe_dump(fixed, default_flow_style=True).strip()}"
    return out
