"""What every node of the loop shares beyond its topics and QoS.

A loop node (plant, reference, controller, relay) checks its parameters from
the schema when it is made, tells ``run_node`` that it has finished through
``done`` and ``exit_code``, counts the messages it refuses by reason (with a
throttled warning) and the messages it publishes per topic.

Start by partners, not by reader counts: a node holds its first message
until the nodes it works with are there (``wait_for``: a publisher of each
input it needs, and the ``expected_recorders`` readers asked for), says in
one line when it is ready and what it waits for, and repeats what it still
waits for every ``WAIT_LOG_PERIOD``.  An onlooker (``ros2 topic echo``, a
viewer) publishes no loop topic, so it neither opens nor blocks a start.
Loop topics are transient-local, so a reader matched late still gets what
was published before (``ros.qos``).

One run, one end: the plant publishes its end on the latched ``/run_end``
(``announce_end``); every other node (``follow_run_end``) answers it with
its own counts, says so in one line and is done (exit 0, or 1 when the
plant failed).

A loop node made with ``record`` (the in-process run's recorder) hands every
message of its loop publishers to the recorder as it publishes it, in this
process, instead of the recorder taking it over DDS.
"""

from __future__ import annotations

import time
from collections import Counter

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node

from delayed_arm_sim.interface.topics import RUN_END
from delayed_arm_sim.ros.executor import steady_timer
from delayed_arm_sim.ros.parameters import declare_and_check
from delayed_arm_sim.ros.qos import loop_qos, run_end_qos

#: Wall seconds between two "still waiting for" log lines.
WAIT_LOG_PERIOD = 5.0
#: The node whose end is the run's end.
PLANT = "plant"


def end_counts(status: DiagnosticStatus) -> dict[str, str]:
    """The values of an end message as {key: value}."""
    return {kv.key: kv.value for kv in status.values}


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
        self._loop_publishers: list[LoopPublisher] = []
        self._end_pub = self.create_publisher(DiagnosticStatus, RUN_END, run_end_qos())

    def parameter_section(self) -> str:
        """The section of the parameter file this node reads: its name."""
        return self.get_name()

    def loop_publisher(self, msg_type, topic: str) -> LoopPublisher:
        """A counting publisher of a loop topic; with an in-process recorder
        (``record``), one whose every message also goes to the recorder."""
        publisher = self.create_publisher(msg_type, topic, loop_qos())
        take = self._record(publisher.topic_name) if self._record is not None else None
        wrapped = LoopPublisher(publisher, take)
        self._loop_publishers.append(wrapped)
        return wrapped

    def loop_subscription(self, msg_type, topic: str, callback):
        """A subscription of a loop topic, taking the serialized bytes."""
        return self.create_subscription(msg_type, topic, callback, loop_qos(), raw=True)

    def published(self) -> dict[str, int]:
        """Messages published so far, per (resolved) topic."""
        return {p.topic_name: p.count for p in self._loop_publishers}

    # -- start ------------------------------------------------------------------

    @staticmethod
    def publisher_of(subscription):
        """A need: a publisher of what ``subscription`` takes."""
        return (f"a publisher of {subscription.topic_name}",
                lambda: subscription.get_publisher_count() >= 1)

    def recorders_of(self, *publishers):
        """The needs: ``expected_recorders`` readers of each of ``publishers``."""
        n = self.config.expected_recorders
        return [(f"{n} reader{'s' * (n > 1)} of {p.topic_name}",
                 lambda p=p: p.get_subscription_count() >= n) for p in publishers if n]

    def wait_for(self, needs, then, doing: str | None = None, later: str = "") -> None:
        """Run ``then`` once every need (pairs of text and predicate) holds,
        polled on a steady timer (it must tick before any /clock exists),
        logging what is still awaited every ``WAIT_LOG_PERIOD``; with ``doing``,
        first the line ``ready; <doing> once there are <needs>[, then <later>]``."""
        if doing is not None:
            awaited = [text for text, _ in needs] + ([f"then {later}"] if later else [])
            self.get_logger().info(f"ready; {doing}"
                                   + (f" once there are {', '.join(awaited)}" if awaited else ""))
        logged = time.monotonic()

        def poll():
            nonlocal logged
            missing = [text for text, holds in needs if not holds()]
            if not missing:
                self.destroy_timer(timer)
                then()
            elif time.monotonic() - logged > WAIT_LOG_PERIOD:
                logged = time.monotonic()
                self.get_logger().info(f"still waiting for {', '.join(missing)}")

        timer = steady_timer(self, 0.005, poll)

    # -- end --------------------------------------------------------------------

    def announce_end(self, ok: bool, message: str, extra: dict | None = None) -> None:
        """Publish this node's end on /run_end: its counts (and ``extra``)."""
        values = {**self.published(), **(extra or {})}
        self._end_pub.publish(DiagnosticStatus(
            level=DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR, name=self.get_name(),
            message=message, hardware_id=self.config.run_id,
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))

    def follow_run_end(self) -> None:
        """End with the plant: answer its /run_end with this node's counts."""
        self.create_subscription(DiagnosticStatus, RUN_END, self._on_run_end, run_end_qos())

    def _on_run_end(self, status: DiagnosticStatus) -> None:
        if self.done or status.name != PLANT or status.hardware_id != self.config.run_id:
            return
        self.before_end(status)
        ok = status.level == DiagnosticStatus.OK
        self.announce_end(ok, "answering the plant's end")
        counts = ", ".join(f"{n} {topic}" for topic, n in self.published().items())
        self.get_logger().info(f"end of the run (plant: {status.message}); "
                               f"published {counts or 'nothing'}")
        self.exit_code = 0 if ok else 1
        self.done = True

    def before_end(self, status: DiagnosticStatus) -> None:
        """What a node still does at the plant's end, before it answers."""

    def drop(self, topic: str, reason: str, count: int = 1) -> None:
        """Count ``count`` refused messages (or samples) of ``topic``, with a warning
        at most once a second."""
        self.dropped[reason] += count
        self.get_logger().warn(f"dropped {topic} ({reason}); {self.dropped[reason]} so far",
                               throttle_duration_sec=1.0)


class LoopPublisher:
    """A publisher that counts what it publishes and, with ``take``, hands each
    message to a recorder in this process right after DDS has it: the
    recording costs no delivery, and the bag holds exactly what was published.
    Everything else is the wrapped publisher's."""

    def __init__(self, publisher, take=None):
        self.publisher = publisher
        self.count = 0
        send = publisher.publish

        def publish(data: bytes) -> None:
            send(data)
            self.count += 1
            if take is not None:
                take(data)

        self.publish = publish

    def __getattr__(self, name):
        return getattr(self.publisher, name)
