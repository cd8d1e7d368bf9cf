"""Parameters of the three nodes: one declarative schema, YAML loading, validation.

This is the one place where a parameter is named, typed, defaulted, bounded
and described (``SCHEMA``).  From it come ``DEFAULTS`` (the tree of defaults),
the checks the ``*_config`` functions run, the nodes' ``ParameterDescriptor``s
(``delayed_arm_sim.ros.parameters``), and the README's tables and
``config/paper.yaml`` are tested against it.  ``delayed-arm run`` and the
headless loop call the same functions on a parameter YAML; nothing here
imports ROS.  A bad value raises ``ParameterError`` whose text is one line
naming the parameter and what it must be.

The tree mirrors a ROS 2 parameter file: ``{"/**": {...}, "plant": {...}}``,
each section the content of its ``ros__parameters``.  The model behind the
values is in docs/MODEL.md, the parameters' contract in docs/INTERFACES.md.
"""

from __future__ import annotations

import copy
import functools
import math
import re
import reprlib
from dataclasses import dataclass
from pathlib import Path

import yaml

from delayed_arm_sim.core.timebase import ns_to_seconds, seconds_to_ns

HALF_PI = math.pi / 2

NODE_NAMES = ("plant", "reference", "controller")
SHARED = "/**"

#: Upper bounds that keep a mistyped value from exhausting memory or time.
MAX_DELAY_SAMPLES = 10_000_000
MAX_NN_NODES = 10_000
#: Samples the reference may keep published ahead of /clock (lookahead over
#: T_s), and points per message: bounds that the controller's store of
#: reference samples (twice this plus one message) always holds.
MAX_REFERENCE_AHEAD = 200_000
#: ``run_id``: a frame_id-friendly name, short (it rides in every loop message).
RUN_ID_PATTERN = r"[A-Za-z0-9_.-]{0,64}"
RUN_ID_TEXT = "up to 64 of A-Z a-z 0-9 _ . -"


@dataclass(frozen=True)
class Param:
    """One parameter of the schema.

    ``kind``: "float", "int", "bool", "str" or "pair" (a list of 2 floats,
    [joint 1, joint 2]).  ``low``/``high`` bound a number (each element of a
    pair), inclusive; ``positive`` makes the lower bound 0 exclusive.
    ``live``: a running node takes a new value (``set_parameters``);
    otherwise the parameter is read-only once the node has started.
    ``ros``: declared by rclpy itself (``use_sim_time``), not by the node.
    ``pattern``: what a "str" must match (whole), ``pattern_text`` the same in words.
    """

    name: str
    kind: str
    default: object
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    positive: bool = False
    choices: tuple = ()
    pattern: str = ""  # a string's regular expression (whole match), and in words:
    pattern_text: str = ""
    live: bool = False
    ros: bool = False
    paper: bool = False  # the paper's symbol (not a project addition)

    def bounds_text(self) -> str:
        """The allowed range in words, e.g. "> 0 and <= 1"."""
        parts = []
        if self.positive:
            parts.append("> 0")
        elif self.low is not None:
            parts.append(f">= {self.low:g}")
        if self.high is not None:
            parts.append(f"<= {self.high:g}")
        return " and ".join(parts)


def _p(name, kind, default, description, unit="", **kw) -> Param:
    return Param(name, kind, default, description, unit, **kw)


_POS = {"positive": True}

#: controller.law
LAWS = ("adaptive_nn", "pd_gravity", "computed_torque")
#: The relay sections, in the order the loop passes them, and their models.
DELAY_NODES = ("feedback_delay", "command_delay")
DELAY_MODELS = ("none", "constant", "sinusoid", "jitter")
MAX_SEED = 2**63 - 1


def _transport_delay(route: str) -> tuple[Param, ...]:
    """A relay's parameters (``core.transport_delay``); ``model: none`` relays nothing."""
    return (
        _p("model", "str", "none", f"delay model of {route}", choices=DELAY_MODELS),
        _p("delay", "float", 0.0, "constant: d", "s", low=0.0),
        _p("amplitude", "float", 0.0, "sinusoid: offset + amplitude sin(frequency t + phase)", "s"),
        _p("frequency", "float", 0.0, "sinusoid frequency", "rad/s"),
        _p("phase", "float", 0.0, "sinusoid phase", "rad"),
        _p("offset", "float", 0.0, "sinusoid offset", "s"),
        _p("max", "float", 0.1, "sinusoid clamp, [0, max]", "s", low=0.0),
        _p("jitter.min", "float", 0.0, "jitter: uniform on [min, max)", "s", low=0.0),
        _p("jitter.max", "float", 0.0, "jitter: upper end", "s", low=0.0),
        _p("jitter.seed", "int", 0, "jitter seed", low=0, high=MAX_SEED),
        _p(
            "loss.probability", "float", 0.0, "a lost message is never delivered", low=0.0, high=1.0
        ),
        _p("loss.seed", "int", 0, "loss seed", low=0, high=MAX_SEED),
    )


_NONNEG = {"low": 0.0}
_GAIN = {"positive": True, "live": True, "paper": True}

#: Every parameter, per section of the parameter file.
SCHEMA: dict[str, tuple[Param, ...]] = {
    SHARED: (
        _p(
            "control_period",
            "float",
            0.0002,
            "T_s, the control sample period (zero-order hold)",
            "s",
            positive=True,
            high=1.0,
            paper=True,
        ),
        _p(
            "expected_recorders",
            "int",
            0,
            "recorders each publisher waits for before its first message",
            low=0,
            high=100,
        ),
        _p(
            "run_id",
            "str",
            "",
            "the run's id in every loop message's header.frame_id; a node takes only "
            "messages that carry it (empty: every message, a node started alone)",
            pattern=RUN_ID_PATTERN,
            pattern_text=RUN_ID_TEXT,
        ),
        _p(
            "use_sim_time",
            "bool",
            False,
            "rclpy's own: the node's ROS clock follows /clock",
            ros=True,
            live=True,
        ),
    ),
    "plant": (
        _p("link_mass", "pair", [1.0, 0.7], "m_a, m_b", "kg", paper=True, **_POS),
        _p("link_length", "pair", [0.36, 0.32], "L_a, L_b", "m", paper=True, **_POS),
        _p(
            "link_com",
            "pair",
            [0.18, 0.16],
            "L_ca, L_cb, joint to centre of mass",
            "m",
            paper=True,
            **_POS,
        ),
        _p("link_inertia", "pair", [0.05612, 0.01978], "I_a, I_b", "kg m^2", paper=True, **_POS),
        _p("gravity", "float", 9.81, "g in G(q)", "m/s^2", paper=True),
        _p("initial_position", "pair", [0.0, 0.0], "q(0)", "rad", paper=True),
        _p("initial_velocity", "pair", [0.0, 0.0], "q̇(0)", "rad/s", paper=True),
        _p(
            "delay_term",
            "str",
            "paper",
            "paper: T(q_d) of eq. (72); none: T = 0",
            choices=("paper", "none"),
        ),
        _p("delay.amplitude", "pair", [1.5, 0.7], "ϑ_i amplitude", "s", paper=True),
        _p("delay.frequency", "pair", [0.8, 1.2], "ϑ_i frequency", "rad/s", paper=True),
        _p("delay.phase", "pair", [0.0, HALF_PI], "ϑ_i phase", "rad", paper=True),
        _p("delay.offset", "pair", [0.0, 0.0], "ϑ_i offset", "s", paper=True),
        _p("delay.max", "float", 1.5, "ϑ_max, the clamp of reading 1", "s", **_NONNEG),
        _p("disturbance.amplitude", "pair", [0.5, 1.5], "p_i amplitude", "N m", paper=True),
        _p("disturbance.frequency", "pair", [1.0, 1.0], "p_i frequency", "rad/s", paper=True),
        _p("disturbance.phase", "pair", [0.0, HALF_PI], "p_i phase", "rad", paper=True),
        _p("disturbance.offset", "pair", [1.5, 0.5], "p_i offset", "N m", paper=True),
        _p("lockstep", "bool", True, "step only on the command stamped t_k"),
        _p("substeps", "int", 1, "RK4 steps per control period", low=1, high=1000),
        _p(
            "duration",
            "float",
            0.0,
            "simulated time, then stop; 0: until stopped",
            "s",
            low=0.0,
            high=1e7,
        ),
        _p(
            "effort_limit",
            "pair",
            [0.0, 0.0],
            "|u_i| clamp; 0: none (the paper's)",
            "N m",
            **_NONNEG,
        ),
        _p("max_speed", "float", 500.0, "divergence guard on |q̇_i|", "rad/s", **_POS),
        _p(
            "clock_rate",
            "float",
            1000.0,
            "/clock messages per simulated second",
            "Hz",
            low=1.0,
            high=1e9,
        ),
        _p(
            "clock_readers",
            "int",
            1,
            "lockstep: /clock readers awaited before the first sample, besides "
            "expected_recorders (the reference; 0 for a loop without one)",
            low=0,
            high=100,
        ),
        _p(
            "command_timeout",
            "float",
            2.0,
            "wall time without the awaited command: warn",
            "s",
            positive=True,
            high=1e6,
        ),
        _p(
            "command_timeout_limit",
            "float",
            30.0,
            "wall time without it: stop with an error",
            "s",
            positive=True,
            high=1e6,
        ),
    ),
    "reference": (
        _p("amplitude", "pair", [1.5, 1.5], "y_r,i amplitude", "rad", paper=True),
        _p("frequency", "pair", [1.0, 1.0], "y_r,i frequency", "rad/s", paper=True),
        _p("phase", "pair", [0.0, HALF_PI], "y_r,i phase", "rad", paper=True),
        _p("offset", "pair", [0.0, 0.0], "y_r,i offset", "rad", paper=True),
        _p(
            "preview_points",
            "int",
            100,
            "points per /reference message, T_s apart",
            low=1,
            high=MAX_REFERENCE_AHEAD,
        ),
        _p(
            "lookahead",
            "float",
            0.05,
            "simulated time published ahead of /clock, at most "
            f"{MAX_REFERENCE_AHEAD:,} control periods",
            "s",
            positive=True,
            high=1e6,
        ),
    ),
    "controller": (
        _p("k1", "pair", [19.0, 19.0], "k_1, virtual control s_2^0, eq. (10)", **_GAIN),
        _p(
            "k2",
            "pair",
            [37.0, 37.0],
            "k_2, compensating signal r_2, eq. (15) (reading 6)",
            **_GAIN,
        ),
        _p("k3", "pair", [37.0, 37.0], "k_3, control u, eq. (30)", **_GAIN),
        _p("eta", "pair", [0.01, 0.02], "η, control u, eq. (30)", **_GAIN),
        _p("rho", "float", 0.02, "ϱ, control u, eq. (30)", **_GAIN),
        _p("sigma", "pair", [0.005, 0.001], "σ_i, leakage of the adaptation, eq. (32)", **_GAIN),
        _p("beta", "float", 10.0, "β, adaptation, eq. (32)", **_GAIN),
        _p("gamma", "pair", [0.5, 0.3], "γ_i in Γ_i = γ_i I, adaptation, eq. (32)", **_GAIN),
        _p("filter.a", "float", 0.001, "a in F(t) = a e^(-ω t) + c, eq. (76)", paper=True, **_POS),
        _p("filter.omega", "float", 0.001, "ω in F(t), eq. (76)", "1/s", paper=True, **_POS),
        _p("filter.c", "float", 0.001, "c in F(t), eq. (76)", paper=True, **_POS),
        _p("nn.nodes", "int", 20, "l, RBF nodes per joint", low=1, high=MAX_NN_NODES, paper=True),
        _p("nn.center_min", "float", -2.0, "first RBF centre (reading 7)"),
        _p("nn.center_max", "float", 2.0, "last RBF centre (reading 7)"),
        _p("nn.width", "float", 2.0, "b, RBF width (reading 7)", **_POS),
        _p("nn.enabled", "bool", True, "false drops Ŵ^T S(Z) (an ablation)"),
        _p(
            "singularity_tolerance",
            "float",
            0.0,
            "ε_Y of the switch Y(z̃_2), eq. (26); the paper's is an exact zero",
            low=0.0,
            live=True,
        ),
        _p(
            "diagnostics_every",
            "int",
            5,
            "/controller/diagnostics on every N-th sample",
            low=1,
            high=1_000_000,
        ),
        # the law, and the baselines' gains and nominal model (README "Network delay").
        # Baseline gains: the closed-loop poles of the paper's law linearised at
        # q = 0 without the NN, K_i (s + k1), K_i = k3 + 1/(2 η_i) + 1/(4 ϱ).
        _p("law", "str", "adaptive_nn", "the control law", choices=LAWS),
        _p(
            "pd_gravity.kp",
            "pair",
            [1890.5, 1415.5],
            "K_p of pd_gravity, K_i k1",
            "N m/rad",
            live=True,
            **_POS,
        ),
        _p(
            "pd_gravity.kd",
            "pair",
            [99.5, 74.5],
            "K_d of pd_gravity, K_i",
            "N m s/rad",
            live=True,
            **_POS,
        ),
        _p(
            "computed_torque.kp",
            "pair",
            [6353.0, 37546.0],
            "K_p of computed_torque, K_i k1 / M_ii(0)",
            "1/s^2",
            live=True,
            **_POS,
        ),
        _p(
            "computed_torque.kd",
            "pair",
            [334.4, 1976.1],
            "K_d of computed_torque, K_i / M_ii(0)",
            "1/s",
            live=True,
            **_POS,
        ),
        _p(
            "nominal.link_mass",
            "pair",
            [1.0, 0.7],
            "m̂_a, m̂_b of the baselines' model (unset in a file: the plant's)",
            "kg",
            **_POS,
        ),
        _p("nominal.link_length", "pair", [0.36, 0.32], "L̂_a, L̂_b", "m", **_POS),
        _p("nominal.link_com", "pair", [0.18, 0.16], "L̂_ca, L̂_cb", "m", **_POS),
        _p("nominal.link_inertia", "pair", [0.05612, 0.01978], "Î_a, Î_b", "kg m^2", **_POS),
        _p("nominal.gravity", "float", 9.81, "ĝ", "m/s^2"),
    ),
    # transport delays on the loop's topics (the relay node ``delay``)
    "feedback_delay": _transport_delay("/joint_states -> the controller"),
    "command_delay": _transport_delay("/effort_command -> the plant"),
}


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


#: The schema by section and name.
SPECS: dict[str, dict[str, Param]] = {
    section: {p.name: p for p in params} for section, params in SCHEMA.items()
}

#: Every parameter's default, as a tree (the paper's values, docs/MODEL.md).
DEFAULTS: dict[str, dict] = {
    section: unflatten({p.name: copy.deepcopy(p.default) for p in params})
    for section, params in SCHEMA.items()
}


def node_specs(node: str) -> dict[str, Param]:
    """The parameters one node has: the shared ones and its own."""
    return {**SPECS[SHARED], **SPECS[node]}


def spec_of(name: str, node: str | None = None) -> Param | None:
    """The schema entry of a (dotted) name, in ``node``'s view or in any section."""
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
    if spec.kind == "float" and isinstance(value, int):
        return float(value)
    if spec.kind == "pair" and isinstance(value, (list, tuple)):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 2, 4, 4, 40, 40


def _show(value) -> str:
    """repr of a value for a one-line message, bounded in length and work."""
    return _REPR.repr(value).replace("\n", " ")


class ParameterError(ValueError):
    """A parameter (or parameter file) a user got wrong; its text is one line."""


class _Refused(yaml.YAMLError):
    """What the loader refuses in a parameter file, with the line."""


class _ParamLoader(yaml.SafeLoader):
    """SafeLoader reading 2e-4 and 1.0e9 as floats, as rcl's parser does (YAML 1.1
    wants a dot and a signed exponent), so one file means the same to both.

    It refuses aliases (``*name``: rcl's parser has none, and a tree of nested
    aliases can expand a small file into billions of nodes) and duplicate keys
    (YAML forbids them; PyYAML would keep the last silently).
    """

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _Refused(
                f"line {event.start_mark.line + 1}: aliases (*{event.anchor}) "
                f"are not allowed in a parameter file"
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if key is not None and key in seen:
                raise _Refused(f"line {key_node.start_mark.line + 1}: duplicate key {key!r}")
            seen.add(key)
        return super().construct_mapping(node, deep)


_ParamLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def load_yaml(text: str, what: str):
    """Parse a parameter YAML (a file's text or one ``-p`` value); ParameterError
    naming ``what`` if it is not valid."""
    try:
        return yaml.load(text, Loader=_ParamLoader)
    except _Refused as exc:
        raise ParameterError(f"{what}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark else ""
        raise ParameterError(f"{what}: not valid YAML{line}") from None


# ---------------------------------------------------------------- the tree


def _merge(base: dict, override: dict, where: str, section: str, prefix: str = "") -> None:
    for key, value in override.items():
        if not isinstance(key, str) or key not in base:
            raise ParameterError(f"{where}{prefix}{key}: unknown parameter")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ParameterError(
                    f"{where}{prefix}{key}: must be a mapping of {', '.join(base[key])}"
                )
            _merge(base[key], value, where, section, f"{prefix}{key}.")
        else:
            base[key] = coerce(spec_of(prefix + key, section), value)


def parameter_tree(overrides: dict | None = None) -> dict:
    """The defaults with a parameter file's sections laid over them."""
    tree = copy.deepcopy(DEFAULTS)
    for section, body in (overrides or {}).items():
        name = section.lstrip("/") if section != SHARED else SHARED
        if name not in tree:
            raise ParameterError(
                f"{section}: unknown node (expected /**, {', '.join(NODE_NAMES + DELAY_NODES)})"
            )
        params = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ParameterError(f"{section}: must hold a 'ros__parameters' mapping")
        if name == SHARED:
            # a key under /** applies to every node that has it
            for key, value in params.items():
                owners = [n for n in tree if key in tree[n]]
                if not owners:
                    raise ParameterError(f"/**.{key}: unknown parameter")
                for owner in owners:
                    _merge(tree[owner], {key: value}, f"{section}.", owner)
        else:
            own = {k: v for k, v in params.items() if k not in tree[SHARED]}
            # a shared key in a node's own section overrides /** for that node
            tree[name].update(
                {k: coerce(SPECS[SHARED][k], v) for k, v in params.items() if k in tree[SHARED]}
            )
            _merge(tree[name], own, f"{name}.", name)
    _nominal_from_plant(tree, overrides or {})
    return tree


def _nominal_from_plant(tree: dict, overrides: dict) -> None:
    """controller.nominal.* that the file does not set take the plant's values."""
    body = overrides.get("controller") or overrides.get("/controller") or {}
    params = body.get("ros__parameters") if isinstance(body, dict) else None
    given = params.get("nominal", {}) if isinstance(params, dict) else {}
    given = given if isinstance(given, dict) else {}
    for key in tree["controller"]["nominal"]:
        if key not in given:
            tree["controller"]["nominal"][key] = copy.deepcopy(tree["plant"][key])


#: A parameter file larger than this is refused before it is parsed.
MAX_FILE_BYTES = 1_000_000


def load_parameter_file(path) -> dict:
    """Read a ROS 2 parameter YAML and lay it over the defaults."""
    path = Path(path)
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read parameter file ({exc.strerror})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ParameterError(f"{path}: larger than {MAX_FILE_BYTES} bytes; not a parameter file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    return parameter_text_tree(text, str(path))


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


def _in_bounds(spec: Param, value: float) -> bool:
    if spec.positive and not value > 0:
        return False
    if spec.low is not None and value < spec.low:
        return False
    return spec.high is None or value <= spec.high


def _number(name, value, spec: Param) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: must be a number, got {_show(value)}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    if not _in_bounds(spec, value):
        raise ParameterError(f"{name}: must be {spec.bounds_text()}, got {value!r}")
    return value


def _pair(name, value, spec: Param) -> tuple[float, float]:
    """A per-joint list [joint 1, joint 2] of numbers."""
    kind = f"numbers {spec.bounds_text()} " if spec.bounds_text() else "finite numbers "
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ParameterError(
            f"{name}: must be a list of 2 {kind}[joint 1, joint 2], got {_show(value)}"
        )
    try:
        first, second = (_number(name, v, spec) for v in value)
    except ParameterError:
        raise ParameterError(
            f"{name}: must be a list of 2 {kind}[joint 1, joint 2], got {_show(list(value))}"
        ) from None
    return first, second


def _integer(name, value, spec: Param) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not _in_bounds(spec, value):
        raise ParameterError(f"{name}: must be an integer {spec.bounds_text()}, got {_show(value)}")
    return value


def check(spec: Param, value, name: str | None = None):
    """``value`` checked against ``spec`` (type, length, bounds, choices), as the
    config takes it; ParameterError naming the parameter otherwise."""
    name = name or spec.name
    if spec.kind == "float":
        return _number(name, value, spec)
    if spec.kind == "pair":
        return _pair(name, value, spec)
    if spec.kind == "int":
        return _integer(name, value, spec)
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{name}: must be true or false, got {_show(value)}")
        return value
    if not isinstance(value, str) or (spec.choices and value not in spec.choices):
        allowed = " or ".join(repr(c) for c in spec.choices) or "a string"
        raise ParameterError(f"{name}: must be {allowed}, got {_show(value)}")
    if spec.pattern and not re.fullmatch(spec.pattern, value):
        raise ParameterError(f"{name}: must be {spec.pattern_text}, got {_show(value)}")
    return value


def _value(section: str, params: dict, name: str):
    """The checked value of (dotted) ``name`` in a node's nested parameters ``params``."""
    *groups, leaf = name.split(".")
    node = params
    for depth, group in enumerate(groups):
        node = node[group]
        if not isinstance(node, dict):
            keys = [
                s.name.split(".", 1)[1] for s in SCHEMA[section] if s.name.startswith(group + ".")
            ]
            raise ParameterError(
                f"{'.'.join(groups[: depth + 1])}: must be a mapping of {', '.join(keys)}"
            )
    spec = spec_of(name, section)
    assert spec is not None, name  # the configs ask only for the schema's names
    return check(spec, node[leaf])


def _fields(value, names: str) -> dict:
    """``{field: value(name)}`` for the space-separated schema ``names`` that are
    a config's fields as they stand (``nn.nodes`` -> ``nn_nodes``), checked in
    the order given."""
    return {name.replace(".", "_"): value(name) for name in names.split()}


def _period_ns(name, value) -> int:
    period = check(SPECS[SHARED]["control_period"], value, name)
    ns = seconds_to_ns(period)
    if ns <= 0 or abs(ns - period * 1e9) > 1e-3:
        raise ParameterError(
            f"{name}: must be a positive whole number of nanoseconds, got {value!r}"
        )
    return ns


@dataclass(frozen=True)
class SinusoidParameters:
    """The parameters of offset + amplitude sin(frequency t + phase), per joint
    (the signal they give is ``signals.Sinusoid``)."""

    amplitude: tuple[float, float]
    frequency: tuple[float, float]
    phase: tuple[float, float]
    offset: tuple[float, float]


def _sinusoid_parameters(section, params, prefix="") -> SinusoidParameters:
    return SinusoidParameters(
        *(
            _value(section, params, f"{prefix}{key}")
            for key in ("amplitude", "frequency", "phase", "offset")
        )
    )


def _delay_max(params, period_ns) -> float:
    """ϑ_max, bounded so that its delay line (ϑ_max / h samples) fits in memory."""
    delay_max = _value("plant", params, "delay.max")
    substeps = params["substeps"]
    h = ns_to_seconds(period_ns) / max(1, substeps if isinstance(substeps, int) else 1)
    if delay_max / h > MAX_DELAY_SAMPLES:
        raise ParameterError(
            f"delay.max: at most {MAX_DELAY_SAMPLES * h:g} s at this "
            f"control_period and substeps, got {delay_max!r}"
        )
    return delay_max


@dataclass(frozen=True)
class PlantConfig:
    control_period_ns: int
    link_mass: tuple[float, float]
    link_length: tuple[float, float]
    link_com: tuple[float, float]
    link_inertia: tuple[float, float]
    gravity: float
    initial_position: tuple[float, float]
    initial_velocity: tuple[float, float]
    delay_term: bool
    delay: SinusoidParameters
    delay_max: float
    disturbance: SinusoidParameters
    lockstep: bool
    substeps: int
    duration: float
    effort_limit: tuple[float, float]
    max_speed: float
    clock_period_ns: int
    clock_readers: int
    command_timeout: float
    command_timeout_limit: float
    expected_recorders: int
    run_id: str = ""

    @property
    def steps(self) -> int | None:
        """Control periods in ``duration`` (None: run until stopped)."""
        return round(self.duration * 1e9 / self.control_period_ns) if self.duration else None

    @property
    def clock_every(self) -> int:
        """Samples per /clock message."""
        return self.clock_period_ns // self.control_period_ns


def plant_config(params: dict) -> PlantConfig:
    """Check the plant's nested parameters (docs/MODEL.md: plant, delays, disturbance)."""
    value = functools.partial(_value, "plant", params)

    period_ns = _period_ns("control_period", params["control_period"])
    delay_term = value("delay_term")
    for group in ("delay", "disturbance"):
        value(f"{group}.amplitude")  # a mapping, or a one-line refusal
    clock_rate = value("clock_rate")
    clock_every = max(1, round(1e9 / clock_rate / period_ns))
    timeout = value("command_timeout")
    limit = value("command_timeout_limit")
    if limit < timeout:
        raise ParameterError(
            f"command_timeout_limit: must be at least command_timeout ({timeout}), got {limit}"
        )
    return PlantConfig(
        control_period_ns=period_ns,
        **_fields(
            value,
            "link_mass link_length link_com link_inertia gravity initial_position initial_velocity",
        ),
        delay_term=delay_term == "paper",
        delay=_sinusoid_parameters("plant", params, "delay."),
        delay_max=_delay_max(params, period_ns),
        disturbance=_sinusoid_parameters("plant", params, "disturbance."),
        **_fields(value, "lockstep substeps duration effort_limit max_speed"),
        clock_period_ns=clock_every * period_ns,
        clock_readers=value("clock_readers"),
        command_timeout=timeout,
        command_timeout_limit=limit,
        **_fields(value, "expected_recorders run_id"),
    )


@dataclass(frozen=True)
class ReferenceConfig:
    control_period_ns: int
    signal: SinusoidParameters
    preview_points: int
    lookahead_ns: int
    expected_recorders: int
    run_id: str = ""


def reference_config(params: dict) -> ReferenceConfig:
    """Check the reference's parameters (docs/MODEL.md: reference, assumption 1)."""
    value = functools.partial(_value, "reference", params)
    config = ReferenceConfig(
        control_period_ns=_period_ns("control_period", params["control_period"]),
        signal=_sinusoid_parameters("reference", params),
        preview_points=value("preview_points"),
        lookahead_ns=seconds_to_ns(value("lookahead")),
        **_fields(value, "expected_recorders run_id"),
    )
    ahead = config.lookahead_ns // config.control_period_ns
    if ahead > MAX_REFERENCE_AHEAD:
        raise ParameterError(
            f"lookahead: must be at most {MAX_REFERENCE_AHEAD:,} control periods "
            f"({MAX_REFERENCE_AHEAD * config.control_period_ns / 1e9:g} s at this "
            f"control_period), got {config.lookahead_ns / 1e9:g} s"
        )
    return config


@dataclass(frozen=True)
class ControllerConfig:
    control_period_ns: int
    k1: tuple[float, float]
    k2: tuple[float, float]
    k3: tuple[float, float]
    eta: tuple[float, float]
    rho: float
    sigma: tuple[float, float]
    beta: float
    gamma: tuple[float, float]
    filter_a: float
    filter_omega: float
    filter_c: float
    nn_nodes: int
    nn_center_min: float
    nn_center_max: float
    nn_width: float
    nn_enabled: bool
    singularity_tolerance: float
    diagnostics_every: int
    expected_recorders: int
    law: str = "adaptive_nn"
    pd_kp: tuple[float, float] = (1890.5, 1415.5)
    pd_kd: tuple[float, float] = (99.5, 74.5)
    ct_kp: tuple[float, float] = (6353.0, 37546.0)
    ct_kd: tuple[float, float] = (334.4, 1976.1)
    #: M̂, Ĉ, Ĝ: m_a, m_b, L_a, L_b, L_ca, L_cb, I_a, I_b, g (dynamics.ArmParameters order)
    nominal: tuple = (1.0, 0.7, 0.36, 0.32, 0.18, 0.16, 0.05612, 0.01978, 9.81)
    run_id: str = ""


def controller_config(params: dict) -> ControllerConfig:
    """Check the controller's gains (docs/MODEL.md: controller)."""
    value = functools.partial(_value, "controller", params)

    lo = value("nn.center_min")
    hi = value("nn.center_max")
    if hi < lo:
        raise ParameterError(f"nn.center_max: must be at least nn.center_min ({lo}), got {hi}")
    return ControllerConfig(
        control_period_ns=_period_ns("control_period", params["control_period"]),
        **_fields(
            value, "k1 k2 k3 eta rho sigma beta gamma filter.a filter.omega filter.c nn.nodes"
        ),
        nn_center_min=lo,
        nn_center_max=hi,
        **_fields(
            value,
            "nn.width nn.enabled singularity_tolerance diagnostics_every expected_recorders law",
        ),
        pd_kp=value("pd_gravity.kp"),
        pd_kd=value("pd_gravity.kd"),
        ct_kp=value("computed_torque.kp"),
        ct_kd=value("computed_torque.kd"),
        nominal=_nominal(value),
        run_id=value("run_id"),
    )


def _nominal(value) -> tuple:
    """controller.nominal.* in ArmParameters' order."""
    m, length, com, inertia = (
        value(f"nominal.{key}") for key in ("link_mass", "link_length", "link_com", "link_inertia")
    )
    return (*m, *length, *com, *inertia, value("nominal.gravity"))


@dataclass(frozen=True)
class TransportDelayConfig:
    """A relay's delay model (``core.transport_delay``) and initial value
    (``first``: the sample of t_0, for feedback; ``zero``: zero torque, for commands)."""

    control_period_ns: int
    model: str
    delay: float
    amplitude: float
    frequency: float
    phase: float
    offset: float
    max: float
    jitter_min: float
    jitter_max: float
    jitter_seed: int
    loss_probability: float
    loss_seed: int
    initial: str
    expected_recorders: int
    run_id: str = ""

    @property
    def active(self) -> bool:
        return self.model != "none"


#: What a relay holds before its first message arrives, by section.
DELAY_INITIAL = {"feedback_delay": "first", "command_delay": "zero"}


def transport_delay_config(params: dict, initial: str = "first") -> TransportDelayConfig:
    """Check a relay's parameters (feedback_delay, command_delay)."""
    section = "feedback_delay" if initial == "first" else "command_delay"
    value = functools.partial(_value, section, params)

    lo, hi = value("jitter.min"), value("jitter.max")
    if hi < lo:
        raise ParameterError(f"jitter.max: must be at least jitter.min ({lo}), got {hi}")
    period_ns = _period_ns("control_period", params["control_period"])
    config = TransportDelayConfig(
        control_period_ns=period_ns,
        **_fields(value, "model delay amplitude frequency phase offset max"),
        jitter_min=lo,
        jitter_max=hi,
        **_fields(value, "jitter.seed loss.probability loss.seed"),
        initial=initial,
        **_fields(value, "expected_recorders run_id"),
    )
    largest = {"constant": config.delay, "sinusoid": config.max, "jitter": config.jitter_max}
    if largest.get(config.model, 0.0) * 1e9 / period_ns > MAX_DELAY_SAMPLES:
        raise ParameterError(
            f"delay: at most {ns_to_seconds(MAX_DELAY_SAMPLES * period_ns):g} s "
            f"at this control_period, got {largest[config.model]}"
        )
    return config


CONFIGS = {
    "plant": plant_config,
    "reference": reference_config,
    "controller": controller_config,
    "feedback_delay": lambda p: transport_delay_config(p, "first"),
    "command_delay": lambda p: transport_delay_config(p, "zero"),
}


def transport_delay_configs(tree: dict) -> dict[str, TransportDelayConfig]:
    """{name: TransportDelayConfig} of the relays a tree switches on (model ≠ none),
    each error prefixed with its section's name."""
    out = {}
    for name in DELAY_NODES:
        try:
            config = transport_delay_config(node_parameters(tree, name), DELAY_INITIAL[name])
        except ParameterError as exc:
            raise ParameterError(f"{name}.{exc}") from None
        if config.active:
            out[name] = config
    return out


def experiment_configs(tree: dict) -> tuple[PlantConfig, ReferenceConfig, ControllerConfig]:
    """(PlantConfig, ReferenceConfig, ControllerConfig) of a parameter tree,
    each error prefixed with its node's name."""

    def config(node, make):
        try:
            return make(node_parameters(tree, node))
        except ParameterError as exc:
            raise ParameterError(f"{node}.{exc}") from None

    plant = config("plant", plant_config)
    reference = config("reference", reference_config)
    controller = config("controller", controller_config)
    out = (plant, reference, controller)
    periods = {c.control_period_ns for c in out}
    if len(periods) > 1:
        raise ParameterError(
            "control_period: plant, reference and controller must share "
            "one value (set it under /**)"
        )
    if len({c.run_id for c in out}) > 1:
        # each would refuse the others' messages: the loop would never start
        raise ParameterError(
            "run_id: plant, reference and controller must share one value (set it under /**)"
        )
    if reference.lookahead_ns <= plant.clock_period_ns:
        # the reference publishes up to /clock + lookahead: the loop would starve
        raise ParameterError(
            f"reference.lookahead: must exceed the /clock period "
            f"{ns_to_seconds(plant.clock_period_ns):g} s (plant.clock_rate), "
            f"got {ns_to_seconds(reference.lookahead_ns):g} s"
        )
    return out


# ---------------------------------------------------------------- documentation


def _doc_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if len(repr(value)) <= 8 else f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_doc_value(v) for v in value) + "]"
    return str(value) or '""'


def parameter_table(section: str) -> str:
    """The Markdown table of one section of the schema, as README.md and
    docs/INTERFACES.md carry it (a test keeps them equal to this)."""
    rows = [
        "| parameter | default | unit | allowed | at run time | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for p in SCHEMA[section]:
        allowed = p.bounds_text() or (" or ".join(p.choices) if p.choices else p.pattern_text)
        if p.kind == "pair" and allowed:
            allowed = f"each {allowed}"
        when = "rclpy's" if p.ros else "live" if p.live else "read-only"
        origin = "" if p.paper or p.ros else " (project)"
        rows.append(
            f"| `{p.name}` | {_doc_value(p.default)} | {p.unit} | "
            f"{allowed} | {when} | "
            f"{p.description.replace('|', '&#124;')}{origin} |"
        )
    return "\n".join(rows)
