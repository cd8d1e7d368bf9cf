"""Wait until a node's publishers are matched before its first message.

Loop topics are reliable and volatile: a message published before a
subscriber is matched never reaches it.  In lockstep every node therefore
holds its first message until each publisher has its expected readers (the
loop partner, plus ``expected_recorders``).
"""

from __future__ import annotations


class SubscriberGate:
    """Open once every publisher has at least its minimum subscriber count."""

    def __init__(self, requirements):
        self._requirements = [(pub, n) for pub, n in requirements if n > 0]
        self.is_open = not self._requirements

    def check(self) -> bool:
        if not self.is_open:
            self.is_open = all(pub.get_subscription_count() >= n
                               for pub, n in self._requirements)
        return self.is_open

    def missing(self) -> str:
        """What is still awaited, for a log line."""
        return ", ".join(f"{pub.topic_name} ({pub.get_subscription_count()}/{n})"
                         for pub, n in self._requirements
                         if pub.get_subscription_count() < n)
