"""The loop's QoS as rclpy ``QoSProfile``s: the only part of the interface
contract that needs rclpy (``topics.LOOP_QOS`` is the same as data)."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from delayed_arm_sim.interface.topics import LOOP_QUEUE_DEPTH

#: Depth of /run_end: one end per node of a run, with room for relays.
RUN_END_DEPTH = 16


def loop_qos(depth: int = LOOP_QUEUE_DEPTH) -> QoSProfile:
    """Reliable, transient-local, keep-last(depth): nothing of the loop is
    dropped, and a reader matched after a message was published (a node or a
    recorder started late) still gets it from the writer's history.  A
    volatile reader (``ros2 topic echo``, a viewer) is compatible and gets
    what comes after it matched."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        liveliness=LivelinessPolicy.SYSTEM_DEFAULT,
    )


def run_end_qos() -> QoSProfile:
    """/run_end: latched (transient-local), so a node started after the end learns it."""
    return loop_qos(RUN_END_DEPTH)
