"""The loop's QoS as an rclpy ``QoSProfile``: the only part of the interface
contract that needs rclpy (``interfaces.LOOP_QOS`` is the same as data)."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from delayed_arm_sim.interface.topics import LOOP_QUEUE_DEPTH


def loop_qos(depth: int = LOOP_QUEUE_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep-last(depth): nothing of the loop is dropped."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.SYSTEM_DEFAULT,
    )
