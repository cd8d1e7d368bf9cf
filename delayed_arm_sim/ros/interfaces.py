"""What every node of the loop shares: topic names, types, QoS, stamps.

The contract is ``INTERFACES.md``; this module is its single copy in code.
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from delayed_arm_sim.core.timebase import NS_PER_S

JOINT_NAMES = ("joint1", "joint2")

CLOCK = "/clock"
JOINT_STATES = "/joint_states"
REFERENCE = "/reference"
EFFORT_COMMAND = "/effort_command"
DIAGNOSTICS = "/controller/diagnostics"

#: topic -> ROS type name, in the order a bag lists them.
LOOP_TOPICS = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    REFERENCE: "trajectory_msgs/msg/JointTrajectory",
    EFFORT_COMMAND: "sensor_msgs/msg/JointState",
    DIAGNOSTICS: "sensor_msgs/msg/JointState",     # name: signal labels, position: values
}

#: Depth of every loop queue.  Lockstep keeps at most one sample in flight,
#: but the recorder may lag the loop by many messages; 1000 is ~0.2 s of the
#: 5 kHz loop, more than a recorder that keeps up ever needs.
LOOP_QUEUE_DEPTH = 1000
#: Depth of the loop nodes' own input queues (the plant's /effort_command, the
#: controller's /joint_states and /reference): a burst of other messages on
#: them (10,000 foreign commands, say) must not push out the one the loop
#: awaits.  The queue grows only as far as it is filled.
LOOP_INPUT_DEPTH = 100_000


def loop_qos(depth: int = LOOP_QUEUE_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep-last(depth): nothing of the loop is dropped."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def set_stamp(stamp, t_ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(t_ns, NS_PER_S)
