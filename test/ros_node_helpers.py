"""Shared plumbing of the in-process node tests (test_*_node.py, test_node_params.py).

One private rclpy Context per test, the project's executor on it, and a
``spin_until`` that fails with a message instead of hanging.  Nodes are
destroyed and the context shut down however the test ends.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from delayed_arm_sim.core.params import CONFIGS, node_parameters, parameter_tree, unflatten
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.ros.executor import make_executor
from delayed_arm_sim.ros.qos import loop_qos

#: Wall seconds any single wait may take before the test fails.
WAIT = 10.0


def overrides(params: dict) -> list[Parameter]:
    """{"link_mass": [1.0, 0.7], "nn.enabled": False} -> ROS parameter overrides."""
    return [Parameter(name, value=value) for name, value in params.items()]


def core_config(node: str, params: dict):
    """The checked config a node with these (flat) overrides should build, from
    ``core.params`` alone: what the core is fed in the node-vs-core checks."""
    tree = parameter_tree({node: {"ros__parameters": unflatten(params)}})
    return CONFIGS[node](node_parameters(tree, node))


class Harness:
    """A context, an executor, the nodes on it, and waits with a timeout."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(context=self.context)
        self.nodes = []
        self.probe = self.add(Node("probe", context=self.context))

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def make(self, node_class, params: dict | None = None):
        """Construct a project node on this context with parameter overrides."""
        node = node_class(context=self.context, parameter_overrides=overrides(params or {}))
        return self.add(node)

    def subscribe(self, msg_type, topic):
        """Subscribe the probe to ``topic`` (loop QoS); returns the list it fills."""
        received = []
        self.probe.create_subscription(msg_type, topic, received.append, loop_qos())
        return received

    def publisher(self, msg_type, topic):
        return self.probe.create_publisher(msg_type, topic, loop_qos())

    def spin_until(self, condition, what: str, timeout: float = WAIT):
        """Spin until ``condition()``; fail naming ``what`` after ``timeout`` wall s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def wait_matched(self, publisher, count: int = 1):
        """Spin until ``publisher`` has ``count`` matched readers (nothing is lost)."""
        self.spin_until(lambda: publisher.get_subscription_count() >= count,
                        f"{count} subscriber(s) on {publisher.topic_name}")

    def close(self):
        try:
            self.executor.shutdown(timeout_sec=1.0)
        finally:
            for node in reversed(self.nodes):
                node.destroy_node()
            self.context.try_shutdown()


def set_stamp(stamp, t_ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(t_ns, NS_PER_S)
