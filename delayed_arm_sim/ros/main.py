"""The body of every node's ``main``: init, spin until done, shut down.

A bad parameter ends the process with one line on stderr and exit status 2,
never a traceback; Ctrl-C and SIGTERM end it cleanly.  A node says it is
finished by setting ``done`` and ``exit_code``.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim.ros.executor import make_executor, spin_until

RCLError = _rclpy.RCLError
#: Wall seconds a finished node waits for its readers to acknowledge what it
#: published (Fast DDS repairs a lost sample on its next heartbeat, ~3 s).
FLUSH_TIMEOUT = 15.0
UnknownROSArgsError = _rclpy.UnknownROSArgsError


def flush_publishers(node, timeout: float = FLUSH_TIMEOUT) -> bool:
    """Wait until every reliable reader has acknowledged every message ``node``
    published, in short waits so that a signal (which shuts the context down)
    cuts it short.  A node that ends on its own (the plant at its duration)
    must not take its writers away while a lagging recorder still has to have
    a lost sample repaired: that sample would be lost for good."""
    deadline = time.monotonic() + timeout
    pending = list(node.publishers)
    while pending and node.context.ok() and time.monotonic() < deadline:
        try:
            pending = [p for p in pending if not p.wait_for_all_acked(Duration(seconds=0.1))]
        except Exception:                 # a publisher gone with the context
            return False
    return not pending


def run_node(node_class, args=None) -> int:
    name = getattr(node_class, "NODE_NAME", node_class.__name__)
    try:
        rclpy.init(args=args)
    except UnknownROSArgsError as exc:   # e.g. `--ros-args --foo`
        unknown = " ".join(exc.args[0]) if exc.args and isinstance(exc.args[0], list) else exc
        print(f"{name}: cannot start: unknown ROS arguments: {unknown}", file=sys.stderr)
        return 2
    except RCLError as exc:       # e.g. --params-file that is missing or not YAML
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{name}: cannot start: {reason}", file=sys.stderr)
        return 2
    node = None
    code = 0
    try:
        node = node_class()
        executor = make_executor([node])
        spin_until(executor, lambda: node.done)
        flush_publishers(node)
        executor.shutdown()
    except ParameterError as exc:
        print(f"{name}: bad parameter: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            node.destroy_node()     # may still fail (a recorder finishing its file)
            code = code or node.exit_code or 0
        rclpy.try_shutdown()
    return code
