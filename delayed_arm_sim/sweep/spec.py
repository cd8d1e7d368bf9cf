"""The sweep spec (docs/SWEEPS.md): YAML in, checked, expanded into points.

A key is ``<section>.<dotted parameter>``, ``/**`` the global section.  The
points are the grid's combinations (``itertools.product`` of the keys as
written), each crossed with the random draws (grid outer, draws inner); the
draws come from ``numpy.random.default_rng(seed)``, one ``uniform(low, high)``
per key in the order written, so they are the same whatever runs them.
``sets`` (``--set KEY=VALUE``) narrows a grid key to that one value or sets
any other key in the base; ``duration`` replaces the spec's.
Everything is checked before anything runs (every point's tree through
``experiment_configs``); a mistake is a ``SpecError`` of one line naming it.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from delayed_arm_sim.core.params import (
    SHARED,
    ParameterError,
    check,
    experiment_configs,
    load_parameter_file,
    Param,
    load_yaml,
    read_text,
    parameter_tree,
    transport_delay_configs,
)

SPEC_KEYS = ("base", "duration", "bags", "grid", "random")
RANDOM_KEYS = ("count", "seed", "uniform")
DEFAULT_DURATION = 20.0
#: A spec beyond this many points is surely a typo (and would not fit a table).
MAX_POINTS = 1_000_000
#: The spec's own values as parameters, and what a uniform bound is: a
#: number, or a per-joint pair.
SPEC_PARAMS = {p.name: p for p in (
    Param("duration", "float", DEFAULT_DURATION, bounds="> 0"),
    Param("bags", "bool", False),
    Param("random.count", "int", 0, bounds=">= 0"),
    Param("random.seed", "int", 0, bounds=">= 0"),
    Param("number", "float", 0.0),
    Param("pair", "pair", [0.0, 0.0]),
)}


class SpecError(ValueError):
    """A sweep spec that cannot be run; its text is one line naming the mistake."""


@dataclass(frozen=True)
class Point:
    index: int
    values: dict                      # swept key -> value, in column order
    tree: dict                        # the parameter tree it runs


@dataclass
class SweepSpec:
    path: Path | None
    base_tree: dict
    duration: float
    bags: bool
    grid: dict                        # key -> list of values, as written
    random_count: int = 0
    random_seed: int = 0
    uniform: dict = field(default_factory=dict)    # key -> (low, high)
    _points: list | None = field(default=None, repr=False, compare=False)

    @property
    def keys(self) -> list[str]:
        """The swept keys, grid's first: the columns of results.csv."""
        return [*self.grid, *self.uniform]

    def points(self) -> list[Point]:
        """The points in spec order, built on the first call."""
        if self._points is None:
            draws = self._draws()
            self._points = []
            for combo in itertools.product(*self.grid.values()):
                for draw in draws:
                    values = {**dict(zip(self.grid, combo)), **draw}
                    tree = copy.deepcopy(self.base_tree)
                    for key, value in values.items():
                        set_value(tree, key, value)
                    self._points.append(Point(len(self._points), values, tree))
        return self._points

    def _draws(self) -> list[dict]:
        if not self.uniform:
            return [{}]
        rng = np.random.default_rng(self.random_seed)
        draws = []
        for _ in range(self.random_count):
            draw = {}
            for key, (low, high) in self.uniform.items():
                value = rng.uniform(np.asarray(low, float), np.asarray(high, float))
                draw[key] = np.asarray(value).tolist()
            draws.append(draw)
        return draws

    def as_run(self) -> dict:
        """The spec as run (``DIR/spec.yaml``), its base named by ``base``."""
        doc = {"duration": self.duration, "bags": self.bags,
               "grid": {k: list(v) for k, v in self.grid.items()}}
        if self.uniform:
            doc["random"] = {"count": self.random_count, "seed": self.random_seed,
                             "uniform": {k: [low, high] for k, (low, high) in self.uniform.items()}}
        return doc


# ---------------------------------------------------------------- keys in the tree


def _split(key) -> tuple[str, list[str]]:
    if not isinstance(key, str) or "." not in key:
        raise SpecError(f"{key!r}: a key is <section>.<parameter>, e.g. controller.k3 "
                        f"or /**.control_period")
    if key.startswith(SHARED + "."):
        return SHARED, key[len(SHARED) + 1:].split(".")
    section, *path = key.split(".")
    return section, path


def check_key(tree: dict, key):
    """The value of the one parameter of the tree ``key`` names; SpecError if none."""
    section, path = _split(key)
    if section not in tree:
        names = ", ".join(tree)
        raise SpecError(f"{key}: unknown section {section!r} (expected one of {names})")
    if section != SHARED and path[0] in tree[SHARED]:
        raise SpecError(f"{key}: {path[0]} is a global parameter; sweep it as "
                        f"{SHARED}.{'.'.join(path)}")
    node = tree[section]
    for depth, part in enumerate(path):
        if not isinstance(node, dict) or part not in node:
            where = ".".join([section, *path[:depth + 1]])
            raise SpecError(f"{key}: unknown parameter {where}")
        node = node[part]
    if isinstance(node, dict):
        raise SpecError(f"{key}: a group of parameters; sweep one of "
                        f"{', '.join(f'{key}.{k}' for k in node)}")
    return node


def set_value(tree: dict, key: str, value) -> None:
    section, path = _split(key)
    node = tree[section]
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = copy.deepcopy(value)


# ---------------------------------------------------------------- loading


def _read_yaml(path: Path):
    try:
        return load_yaml(read_text(path, "sweep spec"), str(path))
    except ParameterError as exc:
        raise SpecError(str(exc)) from None


def _checked(key: str, value, name: str | None = None):
    """``value`` through the parameters' check of ``SPEC_PARAMS[key]``."""
    try:
        return check(SPEC_PARAMS[key], value, name)
    except ParameterError as exc:
        raise SpecError(str(exc)) from None


def load_spec(path, check_points: bool = True, sets=None, duration=None) -> SweepSpec:
    """Read and check a spec file (the base included; every point's parameters
    unless not ``check_points``), ``sets`` and ``duration`` applied; raises SpecError."""
    path = Path(path)
    doc = _read_yaml(path)
    if not isinstance(doc, dict):
        raise SpecError(f"{path}: a sweep spec is a mapping with {', '.join(SPEC_KEYS)}")
    try:
        if duration is not None:
            doc["duration"] = duration
        return parse_spec(doc, path.parent, path, check_points, sets or {})
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None


def parse_spec(doc: dict, root: Path, path: Path | None = None,
               check_points: bool = True, sets=None) -> SweepSpec:
    """A spec from its YAML mapping; ``base`` is relative to ``root``."""
    unknown = [k for k in doc if k not in SPEC_KEYS]
    if unknown:
        raise SpecError(f"{unknown[0]}: unknown key (expected {', '.join(SPEC_KEYS)})")
    base = doc.get("base")
    if base is None:
        tree = parameter_tree()
    else:
        if not isinstance(base, str) or not base:
            raise SpecError(f"base: must be the path of a parameter file, got {base!r}")
        try:
            tree = load_parameter_file((root / base).resolve())
        except ParameterError as exc:
            raise SpecError(f"base: {exc}") from None
    duration = _checked("duration", doc.get("duration", DEFAULT_DURATION))
    bags = _checked("bags", doc.get("bags", False))

    grid = doc.get("grid") or {}
    if not isinstance(grid, dict):
        raise SpecError("grid: must map keys to lists of values")
    for key, values in grid.items():
        check_key(tree, key)
        if not isinstance(values, list):
            raise SpecError(f"grid.{key}: must be a list of values, got {values!r}")
        if not values:
            raise SpecError(f"grid.{key}: has no values, so the sweep has no points")

    spec = SweepSpec(path, tree, duration, bags, dict(grid))
    _parse_random(spec, doc.get("random"), tree)
    for key, text in (sets or {}).items():
        try:
            check_key(tree, key)
            value = load_yaml(text, key)
        except (SpecError, ParameterError) as exc:
            raise SpecError(f"--set {exc}") from None
        if key in spec.uniform:
            raise SpecError(f"--set {key}: drawn at random by this spec; it cannot be set")
        if key in spec.grid:
            spec.grid[key] = [value]
        else:
            set_value(tree, key, value)
    if not spec.keys:
        raise SpecError("no points: give a grid, or random with a count and uniform keys")
    n = math.prod(len(v) for v in spec.grid.values()) * (spec.random_count if spec.uniform else 1)
    if n == 0:
        raise SpecError("no points: random.count is 0 and there is no grid")
    if n > MAX_POINTS:
        raise SpecError(f"{n} points: at most {MAX_POINTS}")
    if check_points:
        _check_points(spec, tree)
    return spec


def _parse_random(spec: SweepSpec, random, tree) -> None:
    if random is None:
        return
    if not isinstance(random, dict):
        raise SpecError(f"random: must be a mapping of {', '.join(RANDOM_KEYS)}")
    unknown = [k for k in random if k not in RANDOM_KEYS]
    if unknown:
        raise SpecError(f"random.{unknown[0]}: unknown key (expected {', '.join(RANDOM_KEYS)})")
    spec.random_count = _checked("random.count", random.get("count", 0))
    spec.random_seed = _checked("random.seed", random.get("seed", 0))
    uniform = random.get("uniform") or {}
    if not isinstance(uniform, dict):
        raise SpecError("random.uniform: must map keys to [low, high]")
    for key, bounds in uniform.items():
        shape_of = check_key(tree, key)
        if key in spec.grid:
            raise SpecError(f"{key}: both in grid and in random.uniform")
        name = f"random.uniform.{key}"
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise SpecError(f"{name}: must be [low, high], got {bounds!r}")
        if isinstance(shape_of, bool) or not isinstance(shape_of, (int, float, list)):
            raise SpecError(f"{name}: {key} is not numeric; sweep it in the grid")
        kind = "pair" if isinstance(shape_of, list) else "number"
        low, high = (np.asarray(_checked(kind, b, name)).tolist() for b in bounds)
        if np.any(np.asarray(low) > np.asarray(high)):
            raise SpecError(f"{name}: low must not exceed high, got {bounds!r}")
        spec.uniform[key] = (low, high)
    if spec.random_count and not spec.uniform:
        raise SpecError("random.uniform: random.count is given but no key to draw")


def _check_points(spec: SweepSpec, tree) -> None:
    """Every value alone (in a copy of the base), then every point (its own
    tree, which takes the sweep's duration), through the parameter checks."""
    def check(t, what):
        t["plant"]["duration"] = spec.duration
        try:
            plant = experiment_configs(t)[0]
            transport_delay_configs(t)          # the relays' sections, as run and evaluate do
        except ParameterError as exc:
            raise SpecError(f"{what}: {exc}") from None
        if spec.duration * 1e9 < plant.control_period_ns:
            raise SpecError(f"{what}: duration {spec.duration} is shorter than one "
                            f"control period")

    for key, values in spec.grid.items():
        for value in values:
            alone = copy.deepcopy(tree)
            set_value(alone, key, value)
            check(alone, f"grid.{key} = {value!r}")
    for point in spec.points():
        shown = ", ".join(f"{k}={v!r}" for k, v in point.values.items())
        check(point.tree, f"point {point.index} ({shown})")
