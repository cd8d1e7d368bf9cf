"""The executor every node and the in-process run use, and a spin helper.

rclpy's EventsExecutor (experimental in Jazzy) measured 3–5x faster than the
SingleThreadedExecutor on this loop, so it is the project's choice.  Two of
its habits (seen with rclpy 7.1) shape ``spin_until``: a spin with a timeout
returns only once no event is pending, so a busy loop never gets back to
Python; and a signal that shuts the context down does not end a spin.  So
the stop condition is polled by a timer inside the executor, which completes
a future when the condition holds or the context is shut down.

Timers that must tick while ``/clock`` waits (the start waits, the plant's
watchdog and free-running step, the controller's retry, the recorder's stop
check, this poll) run on a steady clock (``steady_timer``): with
``use_sim_time`` a node's ROS clock stands still until the plant publishes
``/clock``, and the plant publishes only once those timers have fired.
"""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.task import Future

#: Wall seconds between two polls of the stop condition.
POLL_PERIOD = 0.05


def steady_timer(node, period_s: float, callback):
    """A timer of ``node`` on the steady clock, whatever ``use_sim_time`` says."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def make_executor(nodes=(), context=None):
    executor = EventsExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    return executor


def spin_until(executor, done, timeout_sec: float | None = None) -> bool:
    """Spin until ``done()`` is true; False if ``timeout_sec`` passed first.

    Raises ExternalShutdownException if the context is shut down (a signal).
    """
    node = executor.get_nodes()[0]
    context = node.context
    finished = Future()
    deadline = None if timeout_sec is None else time.monotonic() + timeout_sec

    def late() -> bool:
        return deadline is not None and time.monotonic() >= deadline

    def poll():
        if not finished.done() and (done() or not context.ok() or late()):
            finished.set_result(True)

    timer = steady_timer(node, POLL_PERIOD, poll)
    try:
        while not done():
            if not context.ok():
                raise ExternalShutdownException()
            if late():
                return False
            executor.spin_until_future_complete(finished, timeout_sec=POLL_PERIOD)
        return True
    finally:
        if context.ok():
            node.destroy_timer(timer)
