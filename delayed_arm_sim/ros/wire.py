"""Raw subscription bytes -> values, with rclpy's deserializer as the fallback.

``cdr`` reads the plain-CDR buffers Fast DDS delivers; a buffer in another
encoding (another DDS's XCDR2, say) is handed to rclpy: this module is the
project's one rclpy fallback (nodes, recorder, and ``report`` where rclpy is
installed).  A buffer neither can read raises ``MalformedMessage``, which the
nodes count as a bad message.
"""

from __future__ import annotations

import functools
import importlib

from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delayed_arm_sim.ros import cdr
from delayed_arm_sim.ros.interfaces import stamp_to_ns



class MalformedMessage(ValueError):
    pass


def _fallback(data: bytes, cls):
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # rclpy raises a bare RuntimeError-like error
        raise MalformedMessage(f"cannot deserialize {cls.__name__}: {exc}") from None


def _read(fast_read, data: bytes, cls, from_message):
    """``fast_read(data)``; for another encoding, rclpy's message through ``from_message``."""
    try:
        values = fast_read(data)
    except cdr.DECODE_ERRORS as exc:
        raise MalformedMessage(f"malformed {cls.__name__} ({exc})") from None
    return from_message(_fallback(data, cls)) if values is None else values


def _joint_state_values(m):
    return (stamp_to_ns(m.header.stamp), tuple(m.name), tuple(m.position),
            tuple(m.velocity), tuple(m.effort))


def _joint_trajectory_values(m):
    return (stamp_to_ns(m.header.stamp), tuple(m.joint_names),
            [(stamp_to_ns(p.time_from_start), tuple(p.positions), tuple(p.velocities),
              tuple(p.accelerations))
             for p in m.points])


def _clock_values(m):
    return stamp_to_ns(m.clock)


def _float64_multi_array_values(m):
    return tuple(dim.label for dim in m.layout.dim), tuple(m.data)


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the generated Python class; ``MalformedMessage`` if unknown."""
    parts = type_name.split("/")
    try:
        package, namespace, name = parts
        return getattr(importlib.import_module(f"{package}.{namespace}"), name)
    except (ValueError, ImportError, AttributeError):
        raise MalformedMessage(f"{type_name}: message type not installed") from None


_VALUES = {
    "sensor_msgs/msg/JointState": _joint_state_values,
    "trajectory_msgs/msg/JointTrajectory": _joint_trajectory_values,
    "std_msgs/msg/Float64MultiArray": _float64_multi_array_values,
    "rosgraph_msgs/msg/Clock": _clock_values,
}


def values(data: bytes, type_name: str):
    """A buffer in any encoding rclpy reads, as the values ``cdr``'s readers give
    (``read_joint_state``, ``read_joint_trajectory(accelerations=True)``,
    ``read_float64_multi_array``, ``read_clock``)."""
    return _VALUES[type_name](_fallback(data, message_class(type_name)))


def stamp_ns(data: bytes, type_name: str) -> int:
    """The stamp a Clock or a Header-carrying message opens with, ns, in any encoding."""
    stamp = cdr.stamp_ns(data)
    if stamp is not None:
        return stamp
    m = _fallback(data, message_class(type_name))
    return stamp_to_ns(m.clock if hasattr(m, "clock") else m.header.stamp)


def joint_state(reader: cdr.JointStateReader, data: bytes):
    """(stamp_ns, names, position, velocity, effort)."""
    return _read(reader.read, data, JointState, _joint_state_values)


_read_trajectory = functools.partial(cdr.read_joint_trajectory, accelerations=True)


def joint_trajectory(data: bytes, reader: cdr.JointTrajectoryReader | None = None):
    """(stamp_ns, joint_names, [(time_from_start_ns, positions, velocities, accelerations)]);
    ``reader`` (kept by the caller) reads a layout it has seen before faster."""
    fast = _read_trajectory if reader is None else reader.read
    return _read(fast, data, JointTrajectory, _joint_trajectory_values)


def clock(data: bytes) -> int:
    """The stamp of a Clock, ns."""
    return _read(cdr.read_clock, data, Clock, _clock_values)
