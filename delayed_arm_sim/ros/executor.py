"""The executor every node and the in-process run use, and a spin helper.

rclpy's EventsExecutor (experimental in Jazzy) measured 3–5x faster than the
SingleThreadedExecutor on this loop (issue 4), so it is the project's choice.
It spins inside C++; but its ``spin()`` does not return when a signal shuts
the context down (seen with rclpy 7.1), so ``spin_until`` spins in slices of
``POLL_PERIOD`` and checks its stop condition between them, which also lets
Ctrl-C and SIGTERM through as ``ExternalShutdownException``.
"""

from __future__ import annotations

import time

from rclpy.experimental import EventsExecutor
from rclpy.task import Future

#: Wall seconds of one spin slice of ``spin_until``.
POLL_PERIOD = 0.05


def make_executor(nodes=(), context=None):
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def spin_until(executor, done, timeout_sec: float | None = None,
               poll_period: float = POLL_PERIOD) -> bool:
    """Spin until ``done()`` is true; returns False if ``timeout_sec`` passed first."""
    never = Future()
    deadline = None if timeout_sec is None else time.monotonic() + timeout_sec
    while not done():
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            executor.spin_until_future_complete(never, timeout_sec=min(poll_period, left))
        else:
            executor.spin_until_future_complete(never, timeout_sec=poll_period)
    return True
