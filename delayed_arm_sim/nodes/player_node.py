"""The ``player`` node: a bag's messages republished with their recorded timing.

Messages go out serialized (the recorded CDR bytes), in log-time order, each at
``first wall time + (log time - first log time) / rate``; ``/clock`` is one of
the recorded topics and is replayed like the others.  The scheduler sleeps
until the next message is due and publishes every message already due in one
go, so a 25 kHz stream costs no busy core.

Parameters (the table's ``player`` section, README "Parameters"): ``bag``
(path), ``rate`` (0.001 to 1000, default 1.0), ``topics`` (default: all in the bag),
``loop`` (start over when done), ``wait_for_subscribers`` (before the first
message, wait until every topic has this many subscribers).  No wait between
two messages is longer than ``MAX_GAP_S`` (a bag whose log times jump by
years): a longer gap is cut to it, with a warning.
The node exits when done: ``main`` is ``run_node`` with ``Player.run`` in place
of the spin (the player paces itself; it ends without waiting for its readers'
acknowledgements, as ``delayed-arm play`` does).  Publishers use the loop QoS.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.parameter import Parameter

from delayed_arm_sim.bag import BagError, open_bag
from delayed_arm_sim.core.params import SPECS, ParameterError, check
from delayed_arm_sim.ros.qos import loop_qos
from delayed_arm_sim.ros.main import run_node
from delayed_arm_sim.ros.parameters import declare_and_check
from delayed_arm_sim.ros.wire import MalformedMessage, message_class

#: Sleep at most this long at once, to notice a shutdown.
MAX_SLEEP = 0.1
#: Messages due within this much are published now rather than slept for.
SLEEP_THRESHOLD = 0.0005
#: The longest wait between two messages, in wall seconds.
MAX_GAP_S = 10.0


class Player(Node):
    """Republishes a bag; ``run()`` plays it and returns the messages published."""

    NODE_NAME = "player"
    #: What ``run_node`` reports as ``player: error: ...`` (a bag it cannot read).
    ERRORS = (BagError, OSError)

    def __init__(self, bag: str | None = None, rate: float | None = None, topics=None,
                 loop: bool | None = None, wait_for_subscribers: int | None = None, **kwargs):
        overrides = list(kwargs.pop("parameter_overrides", []))
        given = {"bag": None if bag is None else str(bag), "rate": rate,
                 "topics": None if topics is None else list(topics), "loop": loop,
                 "wait_for_subscribers": wait_for_subscribers}
        # checked before rclpy sees them (an int beyond 64 bits is a SystemError there)
        overrides += [Parameter(k, value=check(SPECS[self.NODE_NAME][k], v))
                      for k, v in given.items() if v is not None]
        super().__init__(self.NODE_NAME, parameter_overrides=overrides,
                         automatically_declare_parameters_from_overrides=True, **kwargs)
        self.done = False               # set once run() returns
        self.exit_code = None
        c = declare_and_check(self, self.NODE_NAME)
        bag_path, topics = c.bag, c.topics
        self.rate, self.loop, self.wait_for_subscribers = c.rate, c.loop, c.wait_for_subscribers
        if not bag_path:
            raise ParameterError("parameter 'bag' (bag directory) is required")
        try:
            self.bag = open_bag(bag_path, recover=True)
        except BagError as err:
            raise BagError(f"parameter 'bag': {err}") from None
        if self.bag.truncated:
            self.get_logger().warning(f"{self.bag.mcap_path}: {self.bag.note}")
        topics = topics or list(self.bag.topics)
        for topic in topics:
            if topic not in self.bag.topics:
                raise ParameterError(f"parameter 'topics': {topic} is not in bag {bag_path}")
        self.topics = topics
        qos = loop_qos()
        self._publishers_by_topic = {}
        for topic in topics:
            type_name = self.bag.topics[topic][0]
            try:
                msg_type = message_class(type_name)
            except MalformedMessage:
                raise BagError(f"topic {topic}: message type {type_name!r} is not installed"
                               ) from None
            self._publishers_by_topic[topic] = self.create_publisher(msg_type, topic, qos)
        self.to_play = sum(self.bag.topics[topic][1] for topic in topics)
        self.published = 0

    def _running(self) -> bool:
        return self.context.ok()

    def _sleep_until(self, deadline: float) -> bool:
        """Sleep (in slices) until ``deadline``; False if ROS shut down meanwhile."""
        while True:
            if not self._running():
                return False
            left = deadline - time.monotonic()
            if left <= SLEEP_THRESHOLD:
                return True
            time.sleep(min(left, MAX_SLEEP))

    def wait_for_matches(self) -> bool:
        """Block until every publisher has ``wait_for_subscribers`` subscribers."""
        if self.wait_for_subscribers <= 0:
            return True
        waiting = set(self.topics)
        while waiting:
            if not self._running():
                return False
            waiting = {t for t in waiting
                       if self._publishers_by_topic[t].get_subscription_count()
                       < self.wait_for_subscribers}
            if waiting:
                time.sleep(0.01)
        return True

    def play_once(self) -> bool:
        """One pass over the bag; False if interrupted."""
        publishers = self._publishers_by_topic
        scale = 1.0 / (self.rate * 1e9)
        first_log = None
        start = last_due = 0.0
        for message in self.bag.messages(self.topics):
            if first_log is None:
                first_log, start = message.log_time_ns, time.monotonic()
            due = start + (message.log_time_ns - first_log) * scale
            cut = due - max(time.monotonic(), last_due) - MAX_GAP_S
            if cut > 0:                      # the bag's log times jump: wait MAX_GAP_S
                self.get_logger().warning(f"{message.topic}: the next message is "
                                          f"{cut + MAX_GAP_S:.3g} s away; waiting {MAX_GAP_S:g} s")
                start, due = start - cut, due - cut
            last_due = due
            if due - time.monotonic() > SLEEP_THRESHOLD and not self._sleep_until(due):
                return False
            try:
                publishers[message.topic].publish(message.data)
            except Exception:                # rclpy's errors once shut down meanwhile
                if not self._running():
                    return False
                raise
            self.published += 1
        return self._running()

    def run(self) -> int:
        """Play (repeatedly if ``loop``); returns the number of messages published."""
        self.get_logger().info(
            f"playing {self.bag.path} ({self.to_play} messages) at rate {self.rate:g}")
        if self.to_play and self.wait_for_matches():
            while self.play_once() and self.loop:
                pass
        if self._running():
            self.get_logger().info(f"published {self.published} messages")
        self.done = True
        return self.published


def main(args=None):
    return run_node(Player, args, run=Player.run)


if __name__ == "__main__":
    raise SystemExit(main())
