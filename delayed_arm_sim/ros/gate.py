"""Wait until a node's publishers are matched before its first message.

Loop topics are reliable and volatile: a message published before a
subscriber is matched never reaches it.  In lockstep every node therefore
holds its first message until each publisher has its expected readers (the
loop partner, plus ``expected_recorders``).
"""

from __future__ import annotations

import time

from delayed_arm_sim.ros.executor import steady_timer

#: Wall seconds between two "waiting for subscribers" log lines.
WAIT_LOG_PERIOD = 5.0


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
        return ", ".join(
            f"{pub.topic_name} ({pub.get_subscription_count()}/{n})"
            for pub, n in self._requirements
            if pub.get_subscription_count() < n
        )

    def then(self, node, on_open, poll_period: float = 0.005):
        """Call ``on_open()`` once the gate opens, polling on a steady-clock timer
        of ``node`` (it must tick before any /clock exists) and logging what is awaited every WAIT_LOG_PERIOD seconds meanwhile."""
        logged = [time.monotonic()]

        def poll():
            if not self.check():
                if time.monotonic() - logged[0] > WAIT_LOG_PERIOD:
                    logged[0] = time.monotonic()
                    node.get_logger().info(f"waiting for subscribers: {self.missing()}")
                return
            timer.cancel()
            node.destroy_timer(timer)
            on_open()

        timer = steady_timer(node, poll_period, poll)
        return timer
