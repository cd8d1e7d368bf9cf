"""Raw subscription bytes -> values, with rclpy's deserializer as the fallback.

``cdr`` reads the plain-CDR buffers Fast DDS delivers; a buffer in another
encoding (another DDS's XCDR2, say) is handed to rclpy.  A buffer neither can
read raises ``MalformedMessage``, which the nodes count as a bad message.
"""

from __future__ import annotations

import struct

from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delayed_arm_sim.ros import cdr
from delayed_arm_sim.ros.interfaces import stamp_to_ns

_BROKEN = (struct.error, UnicodeDecodeError, IndexError, ValueError)


class MalformedMessage(ValueError):
    pass


def _fallback(data: bytes, cls):
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # rclpy raises a bare RuntimeError-like error
        raise MalformedMessage(f"cannot deserialize {cls.__name__}: {exc}") from None


def joint_state(reader: cdr.JointStateReader, data: bytes):
    """(stamp_ns, names, position, velocity, effort)."""
    try:
        values = reader.read(data)
    except _BROKEN as exc:
        raise MalformedMessage(f"malformed JointState ({exc})") from None
    if values is None:
        m = _fallback(data, JointState)
        values = (stamp_to_ns(m.header.stamp), tuple(m.name), tuple(m.position),
                  tuple(m.velocity), tuple(m.effort))
    return values


def joint_trajectory(data: bytes):
    """(stamp_ns, joint_names, [(time_from_start_ns, positions, velocities)])."""
    try:
        values = cdr.read_joint_trajectory(data)
    except _BROKEN as exc:
        raise MalformedMessage(f"malformed JointTrajectory ({exc})") from None
    if values is None:
        m = _fallback(data, JointTrajectory)
        values = (stamp_to_ns(m.header.stamp), tuple(m.joint_names),
                  [(stamp_to_ns(p.time_from_start), tuple(p.positions), tuple(p.velocities))
                   for p in m.points])
    return values


def clock(data: bytes) -> int:
    try:
        values = cdr.read_clock(data)
    except _BROKEN as exc:
        raise MalformedMessage(f"malformed Clock ({exc})") from None
    if values is None:
        values = stamp_to_ns(_fallback(data, Clock).clock)
    return values
