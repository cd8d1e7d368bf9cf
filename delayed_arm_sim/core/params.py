"""Parameters of the three nodes: the paper's values, YAML loading, validation.

This is the one place where a parameter is named, defaulted and checked.  The
nodes declare what ``DEFAULTS`` lists and hand what they read to the
``*_config`` functions below; ``delayed-arm run`` and the headless loop call the
same functions on a parameter YAML.  A bad value raises ``ParameterError``
whose text is one line naming the parameter and what it must be.

The tree mirrors a ROS 2 parameter file: ``{"/**": {...}, "plant": {...}}``,
each section the content of its ``ros__parameters``.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from delayed_arm_sim.core.timebase import seconds_to_ns

HALF_PI = math.pi / 2

NODE_NAMES = ("plant", "reference", "controller")
SHARED = "/**"

#: Every parameter, with the paper's value (MODEL.md) or the project's default.
DEFAULTS: dict[str, dict] = {
    SHARED: {
        "control_period": 0.0002,     # T_s, s (MODEL.md, "Sampling")
        "expected_recorders": 0,      # recorders each publisher waits for before its first message
    },
    "plant": {
        "link_mass": [1.0, 0.7],                # m_a, m_b, kg
        "link_length": [0.36, 0.32],            # L_a, L_b, m
        "link_com": [0.18, 0.16],               # L_ca, L_cb, m
        "link_inertia": [0.05612, 0.01978],     # I_a, I_b, kg m^2
        "gravity": 9.81,                        # g, m/s^2
        "initial_position": [0.0, 0.0],         # q(0)
        "initial_velocity": [0.0, 0.0],         # q̇(0)
        "delay_term": "paper",                  # paper: T of eq. (72); none: T = 0
        "delay": {                              # ϑ_i(t), clamped to [0, max]
            "amplitude": [1.5, 0.7],
            "frequency": [0.8, 1.2],
            "phase": [0.0, HALF_PI],
            "offset": [0.0, 0.0],
            "max": 1.5,
        },
        "disturbance": {                        # p(t)
            "amplitude": [0.5, 1.5],
            "frequency": [1.0, 1.0],
            "phase": [0.0, HALF_PI],
            "offset": [1.5, 0.5],
        },
        "lockstep": True,              # step only on the command stamped t_k
        "substeps": 1,                 # RK4 steps per control period
        "duration": 0.0,               # simulated s, then stop; 0: run until stopped
        "effort_limit": [0.0, 0.0],    # |u_i| clamp, N m; 0: no limit (the paper's)
        "max_speed": 500.0,            # divergence guard on |q̇_i|, rad/s
        "clock_rate": 1000.0,          # /clock messages per simulated second
        "command_timeout": 2.0,        # wall s without the awaited command: warn
        "command_timeout_limit": 30.0, # wall s without it: stop with an error
    },
    "reference": {                     # y_r,i = offset + amplitude sin(frequency t + phase)
        "amplitude": [1.5, 1.5],
        "frequency": [1.0, 1.0],
        "phase": [0.0, HALF_PI],
        "offset": [0.0, 0.0],
        "preview_points": 100,         # points per /reference message, T_s apart
        "lookahead": 0.05,             # simulated s published ahead of /clock
    },
    "controller": {
        "k1": [19.0, 19.0],
        "k2": [37.0, 37.0],
        "k3": [37.0, 37.0],
        "eta": [0.01, 0.02],
        "rho": 0.02,
        "sigma": [0.005, 0.001],
        "beta": 10.0,
        "gamma": [0.5, 0.3],
        "filter": {"a": 0.001, "omega": 0.001, "c": 0.001},
        "nn": {"nodes": 20, "center_min": -2.0, "center_max": 2.0,
               "width": 2.0, "enabled": True},
        "singularity_tolerance": 0.0,  # ε_Y of eq. (26)
        "diagnostics_every": 5,        # publish /controller/diagnostics every N-th sample
    },
}


class _Yaml12Floats(yaml.SafeLoader):
    """SafeLoader reading 2e-4 and 1.0e9 as floats, as rcl's parser does (YAML 1.1
    wants a dot and a signed exponent), so one file means the same to both."""


_Yaml12Floats.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))

#: Upper bounds that keep a mistyped value from exhausting memory.
MAX_DELAY_SAMPLES = 10_000_000
MAX_NN_NODES = 10_000


class ParameterError(ValueError):
    """A parameter (or parameter file) a user got wrong; its text is one line."""


# ---------------------------------------------------------------- the tree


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


def unflatten(flat: dict) -> dict:
    tree: dict = {}
    for name, value in flat.items():
        *parents, leaf = name.split(".")
        node = tree
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def node_defaults(node: str) -> dict:
    """The flat defaults one node declares: the shared keys and its own."""
    return {**flatten(DEFAULTS[SHARED]), **flatten(DEFAULTS[node])}


def _merge(base: dict, override: dict, where: str) -> None:
    for key, value in override.items():
        if key not in base:
            raise ParameterError(f"{where}{key}: unknown parameter")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ParameterError(f"{where}{key}: must be a mapping of "
                                     f"{', '.join(base[key])}")
            _merge(base[key], value, f"{where}{key}.")
        else:
            base[key] = value


def parameter_tree(overrides: dict | None = None) -> dict:
    """The defaults with a parameter file's sections laid over them."""
    tree = copy.deepcopy(DEFAULTS)
    for section, body in (overrides or {}).items():
        name = section.lstrip("/") if section != SHARED else SHARED
        if name not in tree:
            raise ParameterError(f"{section}: unknown node (expected /**, "
                                 f"{', '.join(NODE_NAMES)})")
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
                    _merge(tree[owner], {key: value}, f"{section}.")
        else:
            own = {k: v for k, v in params.items() if k not in tree[SHARED]}
            # a shared key in a node's own section overrides /** for that node
            tree[name].update({k: v for k, v in params.items() if k in tree[SHARED]})
            _merge(tree[name], own, f"{name}.")
    return tree


def load_parameter_file(path) -> dict:
    """Read a ROS 2 parameter YAML and lay it over the defaults."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read parameter file ({exc.strerror})") from None
    try:
        data = yaml.load(text, Loader=_Yaml12Floats)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" at line {mark.line + 1}" if mark else ""
        raise ParameterError(f"{path}: not valid YAML{line}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: must be a mapping of node names to ros__parameters")
    try:
        return parameter_tree(data)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None


def node_parameters(tree: dict, node: str) -> dict:
    """The nested parameters one node sees: shared keys and its own section."""
    return {**copy.deepcopy(tree[SHARED]), **copy.deepcopy(tree[node])}


# ---------------------------------------------------------------- checks


def _number(name, value, *, positive=False, nonnegative=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    if positive and value <= 0:
        raise ParameterError(f"{name}: must be positive, got {value!r}")
    if nonnegative and value < 0:
        raise ParameterError(f"{name}: must be non-negative, got {value!r}")
    return value


def _pair(name, value, **sign) -> tuple[float, float]:
    """A per-joint list [joint 1, joint 2] of numbers."""
    kind = ("positive " if sign.get("positive") else
            "non-negative " if sign.get("nonnegative") else "")
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ParameterError(f"{name}: must be a list of 2 {kind}numbers "
                             f"[joint 1, joint 2], got {value!r}")
    try:
        return tuple(_number(name, v, **sign) for v in value)
    except ParameterError:
        raise ParameterError(f"{name}: must be a list of 2 {kind}finite numbers "
                             f"[joint 1, joint 2], got {list(value)!r}") from None


def _integer(name, value, *, minimum=1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    return value


def _boolean(name, value) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(f"{name}: must be true or false, got {value!r}")
    return value


def _period_ns(name, value) -> int:
    period = _number(name, value, positive=True)
    ns = seconds_to_ns(period)
    if ns <= 0 or abs(ns - period * 1e9) > 1e-3:
        raise ParameterError(f"{name}: must be a positive whole number of "
                             f"nanoseconds, got {value!r}")
    return ns


@dataclass(frozen=True)
class Sinusoidal:
    """offset + amplitude sin(frequency t + phase), per joint."""

    amplitude: tuple[float, float]
    frequency: tuple[float, float]
    phase: tuple[float, float]
    offset: tuple[float, float]


def _sinusoidal(prefix, section) -> Sinusoidal:
    return Sinusoidal(*(_pair(f"{prefix}{key}", section[key])
                        for key in ("amplitude", "frequency", "phase", "offset")))


def _delay_max(value, period_ns, substeps) -> float:
    """ϑ_max, bounded so that its delay line (ϑ_max / h samples) fits in memory."""
    delay_max = _number("delay.max", value, nonnegative=True)
    h = period_ns / 1e9 / max(1, substeps if isinstance(substeps, int) else 1)
    if delay_max / h > MAX_DELAY_SAMPLES:
        raise ParameterError(f"delay.max: at most {MAX_DELAY_SAMPLES * h:g} s at this "
                             f"control_period and substeps, got {delay_max!r}")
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
    delay: Sinusoidal
    delay_max: float
    disturbance: Sinusoidal
    lockstep: bool
    substeps: int
    duration: float
    effort_limit: tuple[float, float]
    max_speed: float
    clock_period_ns: int
    command_timeout: float
    command_timeout_limit: float
    expected_recorders: int

    @property
    def steps(self) -> int | None:
        """Control periods in ``duration`` (None: run until stopped)."""
        return round(self.duration * 1e9 / self.control_period_ns) if self.duration else None

    @property
    def clock_every(self) -> int:
        """Samples per /clock message."""
        return self.clock_period_ns // self.control_period_ns


def plant_config(params: dict) -> PlantConfig:
    """Check the plant's nested parameters (MODEL.md: plant, delays, disturbance)."""
    p = params
    period_ns = _period_ns("control_period", p["control_period"])
    if p["delay_term"] not in ("paper", "none"):
        raise ParameterError(f"delay_term: must be 'paper' or 'none', got {p['delay_term']!r}")
    if not isinstance(p["delay"], dict) or not isinstance(p["disturbance"], dict):
        raise ParameterError("delay, disturbance: must be mappings")
    clock_rate = _number("clock_rate", p["clock_rate"], positive=True)
    clock_every = max(1, round(1e9 / clock_rate / period_ns))
    timeout = _number("command_timeout", p["command_timeout"], positive=True)
    limit = _number("command_timeout_limit", p["command_timeout_limit"], positive=True)
    if limit < timeout:
        raise ParameterError(f"command_timeout_limit: must be at least command_timeout "
                             f"({timeout}), got {limit}")
    return PlantConfig(
        control_period_ns=period_ns,
        link_mass=_pair("link_mass", p["link_mass"], positive=True),
        link_length=_pair("link_length", p["link_length"], positive=True),
        link_com=_pair("link_com", p["link_com"], positive=True),
        link_inertia=_pair("link_inertia", p["link_inertia"], positive=True),
        gravity=_number("gravity", p["gravity"]),
        initial_position=_pair("initial_position", p["initial_position"]),
        initial_velocity=_pair("initial_velocity", p["initial_velocity"]),
        delay_term=p["delay_term"] == "paper",
        delay=_sinusoidal("delay.", p["delay"]),
        delay_max=_delay_max(p["delay"]["max"], period_ns, p["substeps"]),
        disturbance=_sinusoidal("disturbance.", p["disturbance"]),
        lockstep=_boolean("lockstep", p["lockstep"]),
        substeps=_integer("substeps", p["substeps"]),
        duration=_number("duration", p["duration"], nonnegative=True),
        effort_limit=_pair("effort_limit", p["effort_limit"], nonnegative=True),
        max_speed=_number("max_speed", p["max_speed"], positive=True),
        clock_period_ns=clock_every * period_ns,
        command_timeout=timeout,
        command_timeout_limit=limit,
        expected_recorders=_integer("expected_recorders", p["expected_recorders"], minimum=0),
    )


#: Samples the reference may keep published ahead of /clock (lookahead over
#: T_s), and points per message: bounds that the controller's store of
#: reference samples (twice this plus one message) always holds.
MAX_REFERENCE_AHEAD = 200_000


@dataclass(frozen=True)
class ReferenceConfig:
    control_period_ns: int
    signal: Sinusoidal
    preview_points: int
    lookahead_ns: int
    expected_recorders: int


def reference_config(params: dict) -> ReferenceConfig:
    """Check the reference's parameters (MODEL.md: reference, assumption 1)."""
    p = params
    config = ReferenceConfig(
        control_period_ns=_period_ns("control_period", p["control_period"]),
        signal=_sinusoidal("", p),
        preview_points=_integer("preview_points", p["preview_points"]),
        lookahead_ns=seconds_to_ns(_number("lookahead", p["lookahead"], positive=True)),
        expected_recorders=_integer("expected_recorders", p["expected_recorders"], minimum=0),
    )
    if config.preview_points > MAX_REFERENCE_AHEAD:
        raise ParameterError(f"preview_points: must be at most {MAX_REFERENCE_AHEAD:,}, "
                             f"got {config.preview_points}")
    ahead = config.lookahead_ns // config.control_period_ns
    if ahead > MAX_REFERENCE_AHEAD:
        raise ParameterError(
            f"lookahead: must be at most {MAX_REFERENCE_AHEAD:,} control periods "
            f"({MAX_REFERENCE_AHEAD * config.control_period_ns / 1e9:g} s at this "
            f"control_period), got {config.lookahead_ns / 1e9:g} s")
    return config


def _nodes(value) -> int:
    nodes = _integer("nn.nodes", value)
    if nodes > MAX_NN_NODES:
        raise ParameterError(f"nn.nodes: at most {MAX_NN_NODES}, got {nodes}")
    return nodes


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


def controller_config(params: dict) -> ControllerConfig:
    """Check the controller's gains (MODEL.md: controller)."""
    p = params
    for group, keys in (("filter", ("a", "omega", "c")),
                        ("nn", ("nodes", "center_min", "center_max", "width", "enabled"))):
        if not isinstance(p[group], dict):
            raise ParameterError(f"{group}: must be a mapping of {', '.join(keys)}")
    f, nn = p["filter"], p["nn"]
    lo = _number("nn.center_min", nn["center_min"])
    hi = _number("nn.center_max", nn["center_max"])
    if hi < lo:
        raise ParameterError(f"nn.center_max: must be at least nn.center_min ({lo}), got {hi}")
    return ControllerConfig(
        control_period_ns=_period_ns("control_period", p["control_period"]),
        k1=_pair("k1", p["k1"], positive=True),
        k2=_pair("k2", p["k2"], positive=True),
        k3=_pair("k3", p["k3"], positive=True),
        eta=_pair("eta", p["eta"], positive=True),
        rho=_number("rho", p["rho"], positive=True),
        sigma=_pair("sigma", p["sigma"], positive=True),
        beta=_number("beta", p["beta"], positive=True),
        gamma=_pair("gamma", p["gamma"], positive=True),
        filter_a=_number("filter.a", f["a"], positive=True),
        filter_omega=_number("filter.omega", f["omega"], positive=True),
        filter_c=_number("filter.c", f["c"], positive=True),
        nn_nodes=_nodes(nn["nodes"]),
        nn_center_min=lo,
        nn_center_max=hi,
        nn_width=_number("nn.width", nn["width"], positive=True),
        nn_enabled=_boolean("nn.enabled", nn["enabled"]),
        singularity_tolerance=_number("singularity_tolerance", p["singularity_tolerance"],
                                      nonnegative=True),
        diagnostics_every=_integer("diagnostics_every", p["diagnostics_every"]),
        expected_recorders=_integer("expected_recorders", p["expected_recorders"], minimum=0),
    )


CONFIGS = {"plant": plant_config, "reference": reference_config,
           "controller": controller_config}


def experiment_configs(tree: dict):
    """(PlantConfig, ReferenceConfig, ControllerConfig) of a parameter tree,
    each error prefixed with its node's name."""
    out = []
    for node in NODE_NAMES:
        try:
            out.append(CONFIGS[node](node_parameters(tree, node)))
        except ParameterError as exc:
            raise ParameterError(f"{node}.{exc}") from None
    periods = {c.control_period_ns for c in out}
    if len(periods) > 1:
        raise ParameterError("control_period: plant, reference and controller must share "
                             "one value (set it under /**)")
    plant, reference, _ = out
    if reference.lookahead_ns <= plant.clock_period_ns:
        # the reference publishes up to /clock + lookahead: the loop would starve
        raise ParameterError(f"reference.lookahead: must exceed the /clock period "
                             f"{plant.clock_period_ns / 1e9:g} s (plant.clock_rate), "
                             f"got {reference.lookahead_ns / 1e9:g} s")
    return tuple(out)
