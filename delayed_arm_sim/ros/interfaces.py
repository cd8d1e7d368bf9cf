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

#: Depth of every loop queue (writers' and readers' histories).  Lockstep
#: keeps at most one sample in flight, but a recorder process starved of CPU
#: on a loaded machine falls far behind: with 1000, its reader dropped the
#: oldest unread samples and the writers dropped unacknowledged ones, for good
#: (issue 13).  100,000 is 20 s of the 5 kHz loop; a history grows only as
#: far as it is filled.  It also keeps a burst of 10,000 foreign commands from
#: pushing out the one the plant awaits.  (KEEP_ALL is no alternative: Fast
#: DDS caps it at 5,000 samples and then fails the publish.)
LOOP_QUEUE_DEPTH = 100_000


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
