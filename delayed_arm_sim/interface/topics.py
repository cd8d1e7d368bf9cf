"""What every node of the loop shares: topic names, types, QoS, stamps, joint order.

The contract is ``docs/INTERFACES.md``; this module is its single copy in code.
No ROS import (the bag code, ``report`` and the headless run use it where
rclpy is absent): the QoS is data here (``LOOP_QOS``, as a bag records it), and
``loop_qos()``, the rclpy ``QoSProfile``, is built in ``ros/qos.py``.  The
message layouts are in ``interface/cdr.py``.
"""

from delayed_arm_sim.core.timebase import NS_PER_S

JOINT_NAMES = ("joint1", "joint2")
_JOINT_ORDERS = {JOINT_NAMES: (0, 1), JOINT_NAMES[::-1]: (1, 0), (): (0, 1)}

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

#: The end of a run, latched: the plant's (diagnostic_msgs/DiagnosticStatus:
#: name = node, hardware_id = run id, level OK or ERROR, message = why, values
#: = messages it published per topic, and ``LAST_CLOCK``), then each other
#: node's answer with its own counts.  docs/INTERFACES.md "Start and end".
RUN_END = "/run_end"
#: The key of the plant's end that holds the stamp of its last /clock, ns.
LAST_CLOCK = "last_clock_ns"

#: The run id (parameter ``run_id``) rides in ``header.frame_id`` of every
#: loop message that has a header (all but /clock): a node given a run id
#: takes only messages that carry it, and counts the others under this reason.
#: Empty (a node started alone): every message is taken, and sent with "".
NOT_THIS_RUN = "not this run's (header.frame_id)"

#: The relays' outputs (node ``delay``): relay name -> (input, output).
FEEDBACK_DELAYED = "/feedback_delay/joint_states"
COMMAND_DELAYED = "/command_delay/effort_command"
DELAY_ROUTES = {
    "feedback_delay": (JOINT_STATES, FEEDBACK_DELAYED),
    "command_delay": (EFFORT_COMMAND, COMMAND_DELAYED),
}
DELAYED_TOPICS = {
    FEEDBACK_DELAYED: "sensor_msgs/msg/JointState",
    COMMAND_DELAYED: "sensor_msgs/msg/JointState",
}

#: Depth of every loop queue (writers' and readers' histories): 4 s of the
#: 5 kHz loop, so that a recorder process starved of CPU falls behind without
#: losing samples, and a burst of foreign commands does not push out the one
#: the plant awaits.  A history keeps what it holds until it is full: the depth
#: is also the memory a long run ends up with per topic.  (Fast DDS caps
#: KEEP_ALL at 5,000 samples and then fails the publish.)
LOOP_QUEUE_DEPTH = 20_000


#: The loop's QoS in rosbag2's terms (``offered_qos_profiles``): what
#: ``ros.qos.loop_qos()`` is, for code without rclpy; ``test_bag_roundtrip`` checks both agree.
LOOP_QOS = {
    "history": "keep_last",
    "depth": LOOP_QUEUE_DEPTH,
    "reliability": "reliable",
    "durability": "transient_local",
    "liveliness": "system_default",
}


def joint_order(names) -> tuple[int, int] | None:
    """Where each of JOINT_NAMES stands in a message's ``names``: (0, 1) in
    order or unnamed, (1, 0) reversed; None for any other names."""
    return _JOINT_ORDERS.get(tuple(names))


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec
