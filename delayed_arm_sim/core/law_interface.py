"""A control law as a plug-in: what it gives, how it is found and checked (docs/LAWS.md).

A law is a module (or any object) with

- ``PARAMETERS``: its own parameters, ``{name: {type, default, text, unit,
  bounds, live}}`` as in core/parameters.yaml, set under ``controller.<law>.*``;
- ``params(config)`` and ``state(config)``: its float64 parameter and state
  arrays, from the controller's config, where the law's own parameters are
  also under their own names (``config.lam``);
- ``step``, compiled for ``STEP`` (``@njit(signature=STEP)``):
  ``step(state, params, t, q1, q2, v1, v2, y1, y2, yd1, yd2, ydd1, ydd2, out)``
  writes u_k into out[0], out[1] and its diagnostics into out[2:], and
  advances its state; the closed loop takes it as an argument, so one
  compiled kernel runs every law;
- ``DIAGNOSTIC_LABELS``: the names of out[2:] (may be empty).

``controller.law`` names it: an entry point of ``GROUP`` (the package's own
three are registered there too), or a module path.  Anything wrong with a
law is one ``LawError`` line naming it.
"""

from __future__ import annotations

import importlib
import math
import re
from dataclasses import dataclass
from functools import cache
from importlib.metadata import entry_points

import numpy as np

from delayed_arm_sim.core import params as P
from delayed_arm_sim.core.jit import njit
from delayed_arm_sim.core.param_yaml import ParameterError
from numba import types  # noqa: I001  (after core.jit has set numba's cache)
from numba.core import config as numba_config
from numba.core.dispatcher import Dispatcher

GROUP = "delayed_arm_sim.laws"
_ARRAY, _F = types.float64[::1], types.float64
#: The step's signature: (state, params, t, q1, q2, q̇1, q̇2, y_r1, y_r2,
#: ẏ_r1, ẏ_r2, ÿ_r1, ÿ_r2, out) -> nothing.
STEP = types.void(_ARRAY, _ARRAY, *([_F] * 11), _ARRAY)
STEP_TYPE = types.FunctionType(STEP)
PIECES = ("PARAMETERS", "params", "state", "step", "DIAGNOSTIC_LABELS")
NAME = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


@njit
def carries_diagnostics(k, every):
    """Whether sample k (k = 0, 1, ...) has its diagnostics published: every
    ``every``-th (``diagnostics_every``), the first one included."""
    return k % every == 0


def diagnostics_count(steps: int, every: int) -> int:
    """How many of samples 0 .. steps − 1 carry diagnostics: ⌈steps / every⌉."""
    return (steps + every - 1) // every


class LawError(ParameterError):
    """What is wrong with a law, in one line."""


@dataclass(frozen=True, eq=False)
class Law:
    """A law found and checked: its name, own parameters (by their own names),
    array builders, compiled step and diagnostics' labels."""

    name: str
    parameters: dict
    build_params: object
    build_state: object
    step: Dispatcher
    labels: tuple

    def own(self, config) -> P.Config:
        """``config`` with the law's own parameters also under their own names."""
        own = {n.replace(".", "_"): getattr(config, f"{self.name}_{n}".replace(".", "_"))
               for n in self.parameters}
        return P.Config(**{**vars(config), **own})

    def arrays(self, config) -> tuple[np.ndarray, np.ndarray]:
        """(state, params) of ``config``, checked: 1-D float64 arrays."""
        config = self.own(config)
        return (self._array("state", self.build_state, config),
                self._array("params", self.build_params, config))

    def _array(self, what, build, config) -> np.ndarray:
        try:
            value = build(config)
        except Exception as exc:  # the law's own code: any failure is its one line
            raise LawError(f"the law {self.name}: {what}(config) failed: {_first(exc)}") from None
        if not isinstance(value, np.ndarray) or value.dtype != np.float64 or value.ndim != 1:
            raise LawError(f"the law {self.name}: {what}(config) must give a 1-D float64 "
                           f"array, got {type(value).__name__} {getattr(value, 'dtype', '')}")
        return np.ascontiguousarray(value)


def _first(exc: BaseException) -> str:
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[0] if lines else ''}".rstrip(": ")


@cache
def installed() -> dict:
    """{name: entry point} of the group."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def find(name: str):
    """The module or object ``name`` names (entry point first, then module path)."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise LawError(f"controller.law: must be an entry point of {GROUP} or a module path, "
                       f"got {name!r}")
    try:
        if name in installed():
            return installed()[name].load()
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if name == exc.name or name.startswith(f"{exc.name}."):
            raise LawError(f"controller.law: no law {name!r}: neither an entry point of {GROUP} "
                           f"({', '.join(sorted(installed()))}) nor a module") from None
        raise LawError(f"the law {name}: its import failed: {_first(exc)}") from None
    except Exception as exc:  # the law's own import: numba's or any other error, one line
        raise LawError(f"the law {name}: its import failed: {_first(exc)}") from None


@cache
def load_law(name: str) -> Law:
    """The law ``name``, checked, its parameters added to the controller's
    table under ``<name>.``; LawError (one line) for anything wrong."""
    found = find(name)
    missing = [p for p in PIECES if not hasattr(found, p)]
    if missing:
        raise LawError(f"the law {name} lacks {', '.join(missing)} (docs/LAWS.md)")
    step = found.step
    if not (numba_config.DISABLE_JIT and callable(step)):  # type: ignore[attr-defined]
        _check_step(name, step)
    labels = found.DIAGNOSTIC_LABELS
    if not isinstance(labels, (list, tuple)) or not all(isinstance(x, str) for x in labels):
        raise LawError(f"the law {name}: DIAGNOSTIC_LABELS must be a list of strings")
    law = Law(name, _own_parameters(name, found.PARAMETERS), found.params, found.state,
              step, tuple(labels))
    P.add_parameters("controller", law.parameters, prefix=f"{name}.")
    return law


def _check_step(name: str, step) -> None:
    """``step`` compiled for ``STEP`` (compiled now if it is lazy); LawError if not."""
    if not isinstance(step, Dispatcher):
        raise LawError(f"the law {name}: step must be a numba @njit function, "
                       f"got {type(step).__name__}")
    if STEP.args not in step.overloads:
        if step.signatures:
            shown = "; ".join(f"({', '.join(map(str, s))})" for s in step.signatures)
            raise LawError(f"the law {name}: step is compiled for {shown}, not "
                           f"law_interface.STEP")
        try:
            step.compile(STEP.args)
        except Exception as exc:  # numba's error, its first line
            raise LawError(f"the law {name}: step does not compile: {_first(exc)}") from None
    returns = step.overloads[STEP.args].signature.return_type  # type: ignore[attr-defined]
    if returns != types.none:
        raise LawError(f"the law {name}: step returns {returns}; it must return nothing")


def _own_parameters(name: str, declared) -> dict:
    try:
        table = P.load_table({"controller": declared}, f"the law {name}: PARAMETERS")
    except ParameterError as exc:
        raise LawError(str(exc)) from None
    taken = {n.replace(".", "_") for n in P.PACKAGE_NAMES} | {"nominal", "control_period_ns"}
    for own in table["controller"]:
        if not NAME.fullmatch(own) or own.replace(".", "_") in taken:
            raise LawError(f"the law {name}: parameter {own!r}: "
                           + ("not a dotted name" if not NAME.fullmatch(own)
                              else "the controller already has that name"))
    return table["controller"]


def add_law_parameters(flat: dict) -> None:
    """Add the parameters of the law ``flat["law"]`` names (errors raised) and
    of every law a key ``<law>.<name>`` names (a sweep's base may set another
    law's; a key that names no law is left for the check to refuse)."""
    name = flat.get("law", P.SPECS["controller"]["law"].default)
    if isinstance(name, str) and NAME.fullmatch(name):
        load_law(name)
    for key in flat:
        if P.spec_of(key, "controller") is None:
            parts = key.split(".")
            for i in range(1, len(parts)):
                try:
                    load_law(".".join(parts[:i]))
                    break
                except LawError:
                    continue


class Controller:
    """The law ``config.law`` names run one sample at a time (the controller node)."""

    def __init__(self, config):
        self.law = load_law(config.law)
        self.state, self.params = self.law.arrays(config)
        self.out = np.zeros(2 + len(self.law.labels))
        self.t_prev = -math.inf

    def set_gains(self, config):
        """New parameters (the live ones), the state kept."""
        self.params = self.law.arrays(config)[1]

    def step(self, t: float, q, qdot, y_r, y_r_dot, diagnostics: bool = True,
             y_r_ddot=(0.0, 0.0)):
        """(u_k, the diagnostics or None) for the sample at t_k (after the last)."""
        if not t > self.t_prev:
            raise ValueError(f"sample time {t} does not follow {self.t_prev}")
        self.t_prev = t
        self.law.step(self.state, self.params, t, q[0], q[1], qdot[0], qdot[1], y_r[0], y_r[1],
                      y_r_dot[0], y_r_dot[1], y_r_ddot[0], y_r_ddot[1], self.out)
        values = self.out.tolist()
        return (values[0], values[1]), (tuple(values[2:]) if diagnostics else None)
