"""Parameters of every node: one table in data, validation, configs.

``parameters.yaml`` beside this module is the one place where a parameter is
named, typed, defaulted, bounded and described, one line each.  From it come
``SPECS`` (its ``Param`` entries by section and name), ``DEFAULTS`` (the tree
of defaults), the checks (``check``), the configs (``config_of``: every
parameter under its name with "_" for ".", plus the few values a node
derives), the nodes' ``ParameterDescriptor``s (``delayed_arm_sim.ros.
parameters``) and, in the tests, the docs' tables and config/paper.yaml.  A
table of the same form, from YAML text or a mapping (``load_table``), can
extend a section (``add_parameters``): a plug-in law's own parameters under
``controller.<law>.*``.  ``delayed-arm
run`` and the headless loop call the same functions on a parameter YAML;
nothing here imports ROS.  A bad value raises ``ParameterError`` whose text
is one line naming the parameter and what it must be.

The tree mirrors a ROS 2 parameter file: ``{"/**": {...}, "plant": {...}}``,
each section the content of its ``ros__parameters``.  The model behind the
values is in docs/MODEL.md, the parameters' contract in docs/INTERFACES.md.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import re
import reprlib
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from delayed_arm_sim.core.param_yaml import ParameterError, load_yaml, read_text
from delayed_arm_sim.core.timebase import ns_to_seconds, seconds_to_ns

SHARED = "/**"
NODE_NAMES = ("plant", "reference", "controller")
#: The relay sections (node ``delay`` under these names), in the order the
#: loop passes them, and what each holds before its first message arrives:
#: the sample of t_0 (feedback) or zero torque (commands).
DELAY_INITIAL = {"feedback_delay": "first", "command_delay": "zero"}
DELAY_NODES = tuple(DELAY_INITIAL)
#: The sections of an experiment's parameter file (the recorder and the
#: player take theirs on their own command line).
TREE_SECTIONS = (SHARED, *NODE_NAMES, *DELAY_NODES)
#: Upper bound on a delay line's samples: a mistyped value must not exhaust memory.
MAX_DELAY_SAMPLES = 10_000_000
#: What a parameter's type may be.
KINDS = ("float", "int", "bool", "str", "pair", "strings")

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 2, 4, 4, 40, 40


def _show(value) -> str:
    """repr of a value for a one-line message, bounded in length and work."""
    return _REPR.repr(value).replace("\n", " ")


# ---------------------------------------------------------------- the table


@dataclass(frozen=True)
class Param:
    """One line of the table (parameters.yaml says what each field means);
    ``low``, ``high`` and ``low_open`` are its ``bounds`` as numbers.  Its
    default must pass its own check."""

    name: str
    type: str
    default: object
    text: str = ""
    unit: str = ""
    bounds: str = ""
    choices: tuple = ()
    pattern: tuple = ("", "")  # a regular expression a str matches whole, and in words
    live: bool = False
    ros: bool = False
    paper: bool = False
    low: float | None = field(default=None, init=False)
    high: float | None = field(default=None, init=False)
    low_open: bool = field(default=False, init=False)

    def __post_init__(self):
        if self.type not in KINDS:
            raise ValueError(f"type: must be one of {', '.join(KINDS)}, got {self.type!r}")
        for part in filter(None, str(self.bounds).split(" and ")):
            match = re.fullmatch(r"(>=|>|<=) *([-+0-9.eE]+)", part)
            if not match:
                raise ValueError(f"bounds: {part!r} is not '> x', '>= x' or '<= x'")
            number = int(match[2]) if match[2].lstrip("-").isdigit() else float(match[2])
            object.__setattr__(self, "high" if match[1] == "<=" else "low", number)
            object.__setattr__(self, "low_open", self.low_open or match[1] == ">")
        check(self, coerce(self, self.default), "its default")


def load_table(source: str | dict, what: str) -> dict[str, dict[str, Param]]:
    """A parameter table, ``{section: {name: {type, default, ...}}}``, from its
    YAML text or its mapping; ParameterError naming ``what`` if it is not one."""
    data = load_yaml(source, what) if isinstance(source, str) else source
    if not isinstance(data, dict) or not all(isinstance(body, dict) for body in data.values()):
        raise ParameterError(f"{what}: must map sections to {{name: {{type, default, ...}}}}")
    table: dict[str, dict[str, Param]] = {}
    for section, body in data.items():
        table[section] = {}
        for name, entry in body.items():
            try:
                table[section][name] = Param(name, **entry)
            except (TypeError, ValueError) as exc:  # not a mapping, a field missing or unknown
                raise ParameterError(f"{what}: {section}.{name}: {exc}") from None
    return table


def unflatten(flat: dict) -> dict:
    tree: dict = {}
    for name, value in flat.items():
        *parents, leaf = name.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def flatten(tree: dict, prefix: str = "") -> dict:
    """{"delay": {"max": 1.5}} -> {"delay.max": 1.5}, as ROS 2 names nested keys."""
    flat = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


#: Every parameter by section of the parameter file and by name, and the
#: experiment's defaults as a tree (the paper's values, docs/MODEL.md).
SPECS: dict[str, dict[str, Param]] = {}
DEFAULTS: dict[str, dict] = {}


def add_parameters(section: str, params: dict[str, Param], prefix: str = "") -> None:
    """Give ``section`` the parameters ``params``, each named ``prefix`` + its name."""
    added = {prefix + n: dataclasses.replace(p, name=prefix + n) for n, p in params.items()}
    SPECS[section] = {**SPECS.get(section, {}), **added}
    if section in TREE_SECTIONS:
        DEFAULTS[section] = unflatten(
            {n: copy.deepcopy(p.default) for n, p in SPECS[section].items()}
        )


def node_specs(node: str) -> dict[str, Param]:
    """The parameters one node has: the shared ones and its own."""
    return {**SPECS[SHARED], **SPECS[node]}


def spec_of(name: str, node: str | None = None) -> Param | None:
    """The table's entry of a (dotted) name, in ``node``'s view or in any section."""
    sections = [SHARED, node] if node else list(SPECS)
    for section in sections:
        if name in SPECS[section]:
            return SPECS[section][name]
    return None


def coerce(spec: Param | None, value):
    """Whole numbers given for a float (or pair) parameter, as floats: rcl types a
    parameter by its value, so [1, 0.7] (mixed) or 9 must not reach it as given."""
    if spec is None or isinstance(value, bool):
        return value
    if spec.type == "float" and isinstance(value, int):
        return float(value)
    if spec.type == "pair" and isinstance(value, (list, tuple)):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


# ---------------------------------------------------------------- the tree


def parameter_tree(overrides: dict | None = None) -> dict:
    """The defaults with a parameter file's sections laid over them: a key under
    /** for every section that has it, a shared key in a node's own section for
    that node; controller.nominal.* left unset take the plant's values."""
    law_parameters(
        "controller",
        {
            k: v
            for section, body in (overrides or {}).items()
            if section.lstrip("/") in ("**", "controller")
            and isinstance(body, dict)
            and isinstance(body.get("ros__parameters"), dict)
            for k, v in flatten(body["ros__parameters"]).items()
        },
    )
    flat = {s: {n: copy.deepcopy(p.default) for n, p in SPECS[s].items()} for s in TREE_SECTIONS}
    given = set()
    for section, body in (overrides or {}).items():
        name = section.lstrip("/") if section != SHARED else SHARED
        if name not in flat:
            raise ParameterError(
                f"{section}: unknown node (expected /**, {', '.join(NODE_NAMES + DELAY_NODES)})"
            )
        params = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ParameterError(f"{section}: must hold a 'ros__parameters' mapping")
        for key, value in flatten(params).items():
            owners = [n for n in flat if key in flat[n]] if name == SHARED else [name]
            if not owners or key not in flat[owners[0]] and key not in flat[SHARED]:
                raise ParameterError(f"{name}.{key}: unknown parameter")
            for owner in owners:
                flat[owner][key] = coerce(spec_of(key, owner), value)
                given.add((owner, key))
    for key in ("link_mass", "link_length", "link_com", "link_inertia", "gravity"):
        if ("controller", f"nominal.{key}") not in given:
            flat["controller"][f"nominal.{key}"] = copy.deepcopy(flat["plant"][key])
    return {section: unflatten(values) for section, values in flat.items()}


def load_parameter_file(path) -> dict:
    """Read a ROS 2 parameter YAML and lay it over the defaults."""
    return parameter_text_tree(read_text(path), str(path))


def parameter_text_tree(text: str, what: str) -> dict:
    """A ROS 2 parameter YAML's text (``what``: where it comes from, for the
    one-line errors) laid over the defaults."""
    data = load_yaml(text, what)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError(f"{what}: must be a mapping of node names to ros__parameters")
    try:
        return parameter_tree(data)
    except ParameterError as exc:
        raise ParameterError(f"{what}: {exc}") from None


def node_parameters(tree: dict, node: str) -> dict:
    """The nested parameters one node sees: shared keys and its own section."""
    return {**copy.deepcopy(tree[SHARED]), **copy.deepcopy(tree[node])}


# ---------------------------------------------------------------- checks


def _number(name, value, spec: Param) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: must be a number, got {_show(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    if not _in_bounds(spec, value):
        raise ParameterError(f"{name}: must be {spec.bounds}, got {value!r}")
    return value


def _in_bounds(spec: Param, value: float) -> bool:
    low_ok = spec.low is None or value > spec.low or (value == spec.low and not spec.low_open)
    return low_ok and (spec.high is None or value <= spec.high)


def check(spec: Param, value, name: str | None = None):
    """``value`` checked against ``spec`` (type, length, bounds, choices, pattern),
    as the config takes it; ParameterError naming the parameter otherwise."""
    name = name or spec.name
    if spec.type == "float":
        return _number(name, value, spec)
    if spec.type == "pair":
        kind = f"numbers {spec.bounds} " if spec.bounds else "finite numbers "
        shown = _show(list(value) if isinstance(value, (list, tuple)) else value)
        if isinstance(value, (list, tuple)) and len(value) == 2:
            try:
                return tuple(_number(name, v, spec) for v in value)
            except ParameterError:
                pass
        raise ParameterError(f"{name}: must be a list of 2 {kind}[joint 1, joint 2], got {shown}")
    if spec.type == "int":
        if isinstance(value, bool) or not isinstance(value, int) or not _in_bounds(spec, value):
            raise ParameterError(f"{name}: must be an integer {spec.bounds}, got {_show(value)}")
        return value
    if spec.type == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{name}: must be true or false, got {_show(value)}")
        return value
    if spec.type == "strings":
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ParameterError(f"{name}: must be a list of strings, got {_show(value)}")
        return list(value)
    if not isinstance(value, str) or (spec.choices and value not in spec.choices):
        allowed = " or ".join(repr(c) for c in spec.choices) or "a string"
        raise ParameterError(f"{name}: must be {allowed}, got {_show(value)}")
    if spec.pattern[0] and not re.fullmatch(spec.pattern[0], value):
        raise ParameterError(f"{name}: must be {spec.pattern[1]}, got {_show(value)}")
    return value


_TABLE = load_table(
    Path(__file__).with_name("parameters.yaml").read_text("utf-8"), "parameters.yaml"
)
for _section in (*TREE_SECTIONS, "recorder", "player"):
    add_parameters(_section, _TABLE["delay" if _section in DELAY_INITIAL else _section])

#: The controller's own parameter names (a plug-in law's may not take one).
PACKAGE_NAMES = frozenset(node_specs("controller"))


def law_parameters(section: str, flat: dict) -> None:
    """For the controller: add to its table the parameters of the laws its
    flat parameters name (``core.law_interface.add_law_parameters``)."""
    if section == "controller":
        from delayed_arm_sim.core.law_interface import add_law_parameters

        add_law_parameters(flat)


#: Samples the reference may keep published ahead of /clock (lookahead over
#: T_s), and points per message: bounds that the controller's store of
#: reference samples (twice this plus one message) always holds.
MAX_REFERENCE_AHEAD = int(SPECS["reference"]["preview_points"].high or 0)


# ---------------------------------------------------------------- configs


class Config(SimpleNamespace):
    """A node's checked parameters, each under its name with "_" for "."
    (``nn.nodes``: ``config.nn_nodes``), and the values the node derives."""


def config_of(section: str, params: dict) -> Config:
    """Check a node's nested parameters (the shared ones and ``section``'s) in
    the table's order, then what ties them together (docs/MODEL.md)."""
    flat = flatten(params)
    law_parameters(section, flat)
    specs = [s for s in node_specs(section).values() if not s.ros]
    config = Config(
        **{s.name.replace(".", "_"): check(s, flat.get(s.name, s.default)) for s in specs}
    )
    ns = seconds_to_ns(config.control_period)
    if ns <= 0 or abs(ns - config.control_period * 1e9) > 1e-3:
        raise ParameterError(
            f"control_period: must be a positive whole number of nanoseconds, "
            f"got {config.control_period!r}"
        )
    config.control_period_ns = ns
    _DERIVED.get(section, lambda c, s: None)(config, section)
    return config


def _at_least(config: Config, name: str, floor: str) -> None:
    value, low = (getattr(config, n.replace(".", "_")) for n in (name, floor))
    if value < low:
        raise ParameterError(f"{name}: must be at least {floor} ({low}), got {value}")


def _sinusoid(config: Config, prefix: str = "") -> Config:
    """offset + amplitude sin(frequency t + phase) per joint (``signals.Sinusoid``)."""
    return Config(
        **{k: getattr(config, prefix + k) for k in ("amplitude", "frequency", "phase", "offset")}
    )


def _plant(c: Config, section: str) -> None:
    c.delay_term = c.delay_term == "paper"
    c.delay, c.disturbance = _sinusoid(c, "delay_"), _sinusoid(c, "disturbance_")
    h = ns_to_seconds(c.control_period_ns) / c.substeps
    if c.delay_max / h > MAX_DELAY_SAMPLES:  # ϑ_max / h samples of delay line
        raise ParameterError(
            f"delay.max: at most {MAX_DELAY_SAMPLES * h:g} s at this "
            f"control_period and substeps, got {c.delay_max!r}"
        )
    _at_least(c, "command_timeout_limit", "command_timeout")
    c.clock_every = max(1, round(1e9 / c.clock_rate / c.control_period_ns))  # samples per /clock
    c.clock_period_ns = c.clock_every * c.control_period_ns
    # control periods in ``duration`` (None: run until stopped)
    c.steps = round(c.duration * 1e9 / c.control_period_ns) if c.duration else None


def _reference(c: Config, section: str) -> None:
    c.signal = _sinusoid(c)
    c.lookahead_ns = seconds_to_ns(c.lookahead)
    if c.lookahead_ns // c.control_period_ns > MAX_REFERENCE_AHEAD:
        raise ParameterError(
            f"lookahead: must be at most {MAX_REFERENCE_AHEAD:,} control periods "
            f"({MAX_REFERENCE_AHEAD * c.control_period_ns / 1e9:g} s at this "
            f"control_period), got {c.lookahead_ns / 1e9:g} s"
        )


def _controller(c: Config, section: str) -> None:
    _at_least(c, "nn.center_max", "nn.center_min")
    # M̂, Ĉ, Ĝ of the baselines in dynamics.ArmParameters' order
    pairs = (c.nominal_link_mass, c.nominal_link_length, c.nominal_link_com, c.nominal_link_inertia)
    c.nominal = (*(v for pair in pairs for v in pair), c.nominal_gravity)


def _relay(c: Config, section: str) -> None:
    _at_least(c, "jitter.max", "jitter.min")
    c.initial = DELAY_INITIAL[section]
    c.active = c.model != "none"
    largest = {"constant": c.delay, "sinusoid": c.max, "jitter": c.jitter_max}.get(c.model, 0.0)
    if largest * 1e9 / c.control_period_ns > MAX_DELAY_SAMPLES:
        raise ParameterError(
            f"delay: at most {ns_to_seconds(MAX_DELAY_SAMPLES * c.control_period_ns):g} s "
            f"at this control_period, got {largest}"
        )


_DERIVED = {"plant": _plant, "reference": _reference, "controller": _controller}
_DERIVED.update(dict.fromkeys(DELAY_NODES, _relay))
#: section -> its config from a node's nested parameters
CONFIGS = {section: functools.partial(config_of, section) for section in SPECS}


def _prefixed(tree: dict, section: str) -> Config:
    try:
        return config_of(section, node_parameters(tree, section))
    except ParameterError as exc:
        raise ParameterError(f"{section}.{exc}") from None


def transport_delay_configs(tree: dict) -> dict[str, Config]:
    """{name: config} of the relays a tree switches on (model ≠ none), each
    error prefixed with its section's name."""
    configs = {name: _prefixed(tree, name) for name in DELAY_NODES}
    return {name: config for name, config in configs.items() if config.active}


def experiment_configs(tree: dict) -> tuple[Config, Config, Config]:
    """The plant's, the reference's and the controller's configs of a parameter
    tree, each error prefixed with its node's name."""
    plant, reference, controller = out = tuple(_prefixed(tree, n) for n in NODE_NAMES)
    for shared, attr in (("control_period", "control_period_ns"), ("run_id", "run_id")):
        # each would refuse the others' messages: the loop would never start
        if len({getattr(c, attr) for c in out}) > 1:
            raise ParameterError(
                f"{shared}: plant, reference and controller must share one value (set it under /**)"
            )
    if reference.lookahead_ns <= plant.clock_period_ns:
        # the reference publishes up to /clock + lookahead: the loop would starve
        raise ParameterError(
            f"reference.lookahead: must exceed the /clock period "
            f"{ns_to_seconds(plant.clock_period_ns):g} s (plant.clock_rate), "
            f"got {ns_to_seconds(reference.lookahead_ns):g} s"
        )
    return plant, reference, controller
