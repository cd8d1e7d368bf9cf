"""Declare a node's parameters from ``core.params.DEFAULTS`` and check them there.

Every parameter is declared with dynamic typing so that a wrong type reaches
our own check (one line naming the parameter) instead of rclpy's exception.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor

from delayed_arm_sim.core.params import CONFIGS, node_defaults, unflatten

_DYNAMIC = ParameterDescriptor(dynamic_typing=True)


def _plain(value):
    """rclpy array values (array.array, tuples) as lists, scalars as they are."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return list(value)


def declare_and_check(node, name: str):
    """Declare ``name``'s parameters on ``node``, read them, return its checked config.

    Raises ``ParameterError`` (one line) for a bad value.
    """
    defaults = node_defaults(name)
    for key, value in defaults.items():
        node.declare_parameter(key, value, _DYNAMIC)
    flat = {key: _plain(node.get_parameter(key).value) for key in defaults}
    return CONFIGS[name](unflatten(flat))
