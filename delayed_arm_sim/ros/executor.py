"""The executor every node and the in-process run use, and a spin helper.

rclpy's EventsExecutor (experimental in Jazzy) measured 3–5x faster than the
SingleThreadedExecutor on this loop (issue 4), so it is the project's choice.
"""

from __future__ import annotations

import rclpy
from rclpy.experimental import EventsExecutor


def make_executor(nodes=(), context=None):
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def spin_until(executor, done, timeout_sec: float = 0.1, context=None) -> None:
    """Spin ``executor`` until ``done()`` is true or the context shuts down."""
    context = context or rclpy.get_default_context()
    while not done() and context.ok():
        executor.spin_once(timeout_sec=timeout_sec)
