"""What every node of the loop shares beyond its topics and QoS.

A loop node (plant, reference, controller, relay) checks its parameters from
the schema when it is made, tells ``run_node`` that it has finished through
``done`` and ``exit_code``, counts the messages it refuses by reason (with a
throttled warning), and holds its first message behind a start gate until
its publishers have their readers: the loop partner, plus the
``expected_recorders`` every publisher waits for.
"""

from __future__ import annotations

from collections import Counter

from rclpy.node import Node

from delayed_arm_sim.ros.gate import SubscriberGate
from delayed_arm_sim.ros.parameters import declare_and_check


class LoopNode(Node):
    """A node of the loop: ``config``, ``done``, ``exit_code``, ``dropped``."""

    def __init__(self, node_name: str, *, on_live=None, **kwargs):
        super().__init__(node_name, **kwargs)
        self.config = declare_and_check(self, self.parameter_section(), on_live=on_live)
        self.dropped = Counter()            # reason -> messages refused
        self.done = False
        self.exit_code = None

    def parameter_section(self) -> str:
        """The section of the parameter file this node reads: its name."""
        return self.get_name()

    def start_gate(self, publishers, then=None) -> SubscriberGate:
        """The gate over ``publishers``, pairs (publisher, loop readers it needs);
        each also waits for the ``expected_recorders``.  ``then`` runs once open."""
        extra = self.config.expected_recorders
        gate = SubscriberGate([(pub, readers + extra) for pub, readers in publishers])
        if then is not None:
            gate.then(self, then)
        return gate

    def drop(self, topic: str, reason: str, count: int = 1) -> None:
        """Count ``count`` refused messages (or samples) of ``topic``, with a warning
        at most once a second."""
        self.dropped[reason] += count
        self.get_logger().warn(f"dropped {topic} ({reason}); {self.dropped[reason]} so far",
                               throttle_duration_sec=1.0)
