"""Raw subscription bytes -> values, with rclpy's deserializer as the fallback.

``cdr`` reads the plain-CDR buffers Fast DDS delivers; a buffer in another
encoding (another DDS's XCDR2, say) is handed to rclpy.  A buffer neither
reads raises ``MalformedMessage``, a message of another run ``NotThisRun``:
both are ``Refused``, which the nodes count by its text.
"""

from __future__ import annotations

import importlib

from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delayed_arm_sim.interface import cdr
from delayed_arm_sim.interface.topics import NOT_THIS_RUN, stamp_to_ns


class Refused(ValueError):
    """A buffer a node does not take; its text is the reason it is counted under."""


class MalformedMessage(Refused):
    """A buffer that neither ``cdr`` nor rclpy reads as its type."""


class NotThisRun(Refused):
    """A message whose header.frame_id is not the run's (``interfaces.NOT_THIS_RUN``)."""

    def __init__(self):
        super().__init__(NOT_THIS_RUN)


def _fallback(data: bytes, cls):
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # rclpy raises a bare RuntimeError-like error
        raise MalformedMessage(f"cannot deserialize {cls.__name__}: {exc}") from None


def _read(fast_read, data: bytes, cls, from_message, frame_id: str = ""):
    """``fast_read(data)``; for another encoding, rclpy's message through
    ``from_message``.  ``frame_id`` (the run id the reader expects): a message
    with another raises ``NotThisRun``, in either path."""
    try:
        values = fast_read(data)
    except cdr.DECODE_ERRORS as exc:
        raise MalformedMessage(f"malformed {cls.__name__} ({exc})") from None
    except cdr.OtherRun:
        raise NotThisRun() from None
    if values is not None:
        return values
    m = _fallback(data, cls)
    if frame_id and m.header.frame_id != frame_id:
        raise NotThisRun()
    return from_message(m)


def _joint_state_values(m):
    return (stamp_to_ns(m.header.stamp), tuple(m.name), tuple(m.position),
            tuple(m.velocity), tuple(m.effort))


def _joint_trajectory_values(m):
    return (stamp_to_ns(m.header.stamp), tuple(m.joint_names),
            [(stamp_to_ns(p.time_from_start), tuple(p.positions), tuple(p.velocities),
              tuple(p.accelerations))
             for p in m.points])


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the generated Python class; ``MalformedMessage`` if unknown."""
    parts = type_name.split("/")
    try:
        package, namespace, name = parts
        return getattr(importlib.import_module(f"{package}.{namespace}"), name)
    except (ValueError, ImportError, AttributeError):
        raise MalformedMessage(f"{type_name}: message type not installed") from None


def stamp_ns(data: bytes, type_name: str) -> int:
    """The stamp a Clock or a Header-carrying message opens with, ns, in any encoding."""
    stamp = cdr.stamp_ns(data)
    if stamp is not None:
        return stamp
    m = _fallback(data, message_class(type_name))
    return stamp_to_ns(m.clock if hasattr(m, "clock") else m.header.stamp)


def frame_id(data: bytes, type_name: str) -> str:
    """header.frame_id of a Header-carrying message in any encoding rclpy reads;
    ``MalformedMessage`` if it cannot be read."""
    try:
        frame = cdr.header_frame_id(data)
    except cdr.DECODE_ERRORS as exc:
        raise MalformedMessage(f"malformed {type_name} ({exc})") from None
    if frame is not None:
        return frame
    return _fallback(data, message_class(type_name)).header.frame_id


def joint_state(reader: cdr.JointStateReader, data: bytes):
    """(stamp_ns, names, position, velocity, effort); ``NotThisRun`` for a
    frame_id other than ``reader.frame_id`` (when that is set)."""
    return _read(reader.read, data, JointState, _joint_state_values, reader.frame_id)


def joint_trajectory(data: bytes, reader: cdr.JointTrajectoryReader):
    """(stamp_ns, joint_names, [(time_from_start_ns, positions, velocities, accelerations)]);
    ``reader`` (kept by the caller) reads a layout it has seen before faster, and
    refuses another run's messages (``NotThisRun``) when given a ``frame_id``."""
    return _read(reader.read, data, JointTrajectory, _joint_trajectory_values, reader.frame_id)


def clock(data: bytes) -> int:
    """The stamp of a Clock, ns."""
    return _read(cdr.stamp_ns, data, Clock, lambda m: stamp_to_ns(m.clock))
