"""The body of every node's ``main``: init, spin until done, shut down.

A bad parameter ends the process with one line on stderr and exit status 2,
never a traceback; Ctrl-C and SIGTERM end it cleanly.  A node says it is
finished by setting ``done`` and ``exit_code``.  ``-p name:=value`` given on
the command line is handed to the node as an explicit override, so it wins
over ``--params-file`` (see ``ros.parameters.ros_arguments``).

Between start and shutdown runs ``spin`` (until ``done``, then the flush), or
the ``run`` given for a node that paces itself instead of reacting to
messages (the player, which only publishes, each message at its recorded
time).  Errors a node class names in ``ERRORS`` (the player's unreadable bag)
are one line ``name: error: ...`` and exit status 2 too.
"""

from __future__ import annotations

import ctypes
import os
import sys
import tempfile
import threading
import time

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim.ros.executor import make_executor, spin_until
from delayed_arm_sim.ros.parameters import ros_arguments

RCLError = _rclpy.RCLError
#: rclpy's own refusals of a parameter value.
RCLPY_PARAMETER_ERRORS = (InvalidParameterTypeException, InvalidParameterValueException)
#: Wall seconds a finished node waits for its readers to acknowledge what it
#: published (Fast DDS repairs a lost sample on its next heartbeat, ~3 s).
FLUSH_TIMEOUT = 15.0
UnknownROSArgsError = _rclpy.UnknownROSArgsError
#: Wall seconds a finished node's teardown may take before the process just ends.
SHUTDOWN_TIMEOUT = 10.0


def init(name: str, args=None):
    """rclpy.init and the node's command-line ``-p`` overrides; None (after
    printing one line) if it cannot start."""
    with tempfile.TemporaryDirectory(prefix=f"delayed_arm_{name}-") as scratch:
        try:
            argv, overrides = ros_arguments(sys.argv if args is None else args, name, scratch)
        except ParameterError as exc:
            print(f"{name}: bad parameter: {exc}", file=sys.stderr)
            return None
        try:
            rclpy.init(args=argv)  # rcl parses the parameter files here
        except UnknownROSArgsError as exc:  # e.g. `--ros-args --foo`
            unknown = " ".join(exc.args[0]) if exc.args and isinstance(exc.args[0], list) else exc
            print(f"{name}: cannot start: unknown ROS arguments: {unknown}", file=sys.stderr)
            return None
        except RCLError as exc:  # e.g. --params-file that is missing
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"{name}: cannot start: {reason}", file=sys.stderr)
            return None
    return overrides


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
        except Exception:  # a publisher gone with the context
            return False
    return not pending


def spin(node) -> None:
    """Spin ``node`` in the project's executor until it is ``done``, then let its
    readers acknowledge what it published."""
    executor = make_executor([node])
    spin_until(executor, lambda: node.done)
    flush_publishers(node)
    executor.shutdown(timeout_sec=SHUTDOWN_TIMEOUT)


def run_node(node_class, args=None, run=spin) -> int:
    """Make the node, ``run(node)``, shut down and end the process with its
    exit status."""
    name = getattr(node_class, "NODE_NAME", node_class.__name__)
    overrides = init(name, args)
    if overrides is None:
        return 2
    node = None
    code = 0
    try:
        node = node_class(parameter_overrides=overrides)
        run(node)
    except ParameterError as exc:
        print(f"{name}: bad parameter: {exc}", file=sys.stderr)
        code = 2
    except RCLPY_PARAMETER_ERRORS as exc:
        print(f"{name}: bad parameter: {str(exc).splitlines()[0]}", file=sys.stderr)
        code = 2
    except getattr(node_class, "ERRORS", ()) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        if node is not None:
            node.destroy_node()  # may still fail (a recorder finishing its file)
            code = code or node.exit_code or 0
        # a finished node must end: whatever of rclpy's or DDS's teardown hangs
        # (seen after a run's end), the process goes after SHUTDOWN_TIMEOUT
        guard = threading.Timer(SHUTDOWN_TIMEOUT, exit_process, (code,))
        guard.daemon = True
        guard.start()
        rclpy.try_shutdown()
    exit_process(code)


def exit_process(code: int):
    """End the process now with ``code``, output flushed: no interpreter
    teardown (DDS threads, rclpy's finalizers), which is where a finished node
    was seen to hang."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    ctypes.CDLL(None).fflush(None)  # C stdio: rcutils' log lines
    os._exit(code)
