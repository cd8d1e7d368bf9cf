"""What every node of the loop shares beyond its topics and QoS.

A loop node (plant, reference, controller, relay) checks its parameters from
the schema when it is made, tells ``run_node`` that it has finished through
``done`` and ``exit_code``, counts the messages it refuses by reason (with a
throttled warning), and holds its first message behind a start gate until
its publishers have their readers: loop topics are reliable and volatile, so
a message published before a subscriber is matched never reaches it.

A loop node made with ``record`` (the in-process run's recorder) hands every
message of its loop publishers to the recorder as it publishes it, in this
process, instead of the recorder taking it over DDS (``loop_publisher``).
"""

from __future__ import annotations

import time
from collections import Counter

from rclpy.node import Node

from delayed_arm_sim.ros.executor import steady_timer
from delayed_arm_sim.ros.parameters import declare_and_check

#: Wall seconds between two "waiting for subscribers" log lines.
WAIT_LOG_PERIOD = 5.0


class LoopNode(Node):
    """A node of the loop: ``config``, ``done``, ``exit_code``, ``dropped``."""

    def __init__(self, node_name: str, *, on_live=None, record=None, **kwargs):
        # every override a declared parameter: what declare_and_check reads
        super().__init__(node_name, automatically_declare_parameters_from_overrides=True, **kwargs)
        self._record = record               # topic -> its recorder callback, or None
        self.config = declare_and_check(self, self.parameter_section(), on_live=on_live)
        self.dropped = Counter()            # reason -> messages refused
        self.done = False
        self.exit_code = None

    def parameter_section(self) -> str:
        """The section of the parameter file this node reads: its name."""
        return self.get_name()

    def loop_publisher(self, msg_type, topic: str, qos):
        """A publisher of a loop topic; with an in-process recorder (``record``),
        one whose every message also goes to the recorder (intra-process)."""
        publisher = self.create_publisher(msg_type, topic, qos)
        take = self._record(publisher.topic_name) if self._record is not None else None
        return publisher if take is None else RecordedPublisher(publisher, take)

    def start_gate(self, publishers, then=None) -> SubscriberGate:
        """The gate over ``publishers``, pairs (publisher, loop readers it needs);
        each also waits for the ``expected_recorders``.  ``then`` runs once open,
        polled on a steady-clock timer (it must tick before any /clock exists)."""
        extra = self.config.expected_recorders
        gate = SubscriberGate([(pub, readers + extra) for pub, readers in publishers])
        if then is None:
            return gate
        logged = time.monotonic()

        def poll():
            nonlocal logged
            if not gate.check():
                if time.monotonic() - logged > WAIT_LOG_PERIOD:
                    logged = time.monotonic()
                    self.get_logger().info(f"waiting for subscribers: {gate.missing()}")
                return
            self.destroy_timer(timer)
            then()

        timer = steady_timer(self, 0.005, poll)
        return gate

    def drop(self, topic: str, reason: str, count: int = 1) -> None:
        """Count ``count`` refused messages (or samples) of ``topic``, with a warning
        at most once a second."""
        self.dropped[reason] += count
        self.get_logger().warn(f"dropped {topic} ({reason}); {self.dropped[reason]} so far",
                               throttle_duration_sec=1.0)


class SubscriberGate:
    """Open once every publisher has at least its minimum subscriber count."""

    def __init__(self, requirements):
        self._requirements = [(pub, n) for pub, n in requirements if n > 0]
        self.is_open = not self._requirements

    def check(self) -> bool:
        if not self.is_open:
            self.is_open = all(pub.get_subscription_count() >= n for pub, n in self._requirements)
        return self.is_open

    def missing(self) -> str:
        """What is still awaited, for a log line."""
        return ", ".join(f"{pub.topic_name} ({pub.get_subscription_count()}/{n})"
                         for pub, n in self._requirements if pub.get_subscription_count() < n)


class RecordedPublisher:
    """A publisher that also hands each message to a recorder in this process,
    right after DDS has it: the recording costs no delivery, and the bag holds
    exactly what was published.  Everything else is the wrapped publisher's."""

    def __init__(self, publisher, take):
        self.publisher = publisher
        send = publisher.publish

        def publish(data: bytes) -> None:
            send(data)
            take(data)

        self.publish = publish

    def __getattr__(self, name):
        return getattr(self.publisher, name)
