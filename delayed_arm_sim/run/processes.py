"""The run with each node in its own OS process (``delayed-arm run --processes``).

The children are the executables ``ros2 run delayed_arm_sim NAME`` starts,
found through the ament index, each given the run's parameter file.  They
start in a session of their own, so a Ctrl-C at the terminal reaches only this
process, which then stops them in order: the loop first, the recorder last,
so the bag is always finalised.  The run ends as a run started by hand
does: the plant publishes its end on ``/run_end``, the other nodes answer
and end, and the recorder ends once it holds every message they announced
(``ros.loop_node``).

Children die with this process: each asks the kernel for a signal when its
parent dies (``PR_SET_PDEATHSIG``: SIGKILL for the loop nodes, SIGTERM for
the recorder, which then finishes its bag), and each inherits the run's
domain-id lock, so the id stays claimed until the last of them has ended.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from delayed_arm_sim.core.params import experiment_configs, transport_delay_configs
from delayed_arm_sim.interface.topics import CLOCK, LOOP_TOPICS
from delayed_arm_sim.ros.isolation import scoped_environ
from delayed_arm_sim.run.loop import INTERRUPTED, LoopOutcome, RunError, recorded_topics, remappings
from delayed_arm_sim.run.progress import Progress

PACKAGE = "delayed_arm_sim"
#: Wall seconds the other nodes may take to end once the plant has (the
#: recorder to catch up: it holds every message by then unless one was lost,
#: which it and the completeness check then name).
DRAIN_TIMEOUT = 10.0
#: Wall seconds a child gets to end after SIGINT before it is killed.
STOP_TIMEOUT = 10.0


def find_executable(name: str, env: dict) -> str:
    """``ros2 run``'s lookup: <prefix of the package>/lib/<package>/<name>."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        with scoped_environ(env, ("AMENT_PREFIX_PATH",)):
            prefix = get_package_prefix(PACKAGE)
    except PackageNotFoundError:
        raise RunError(f"package {PACKAGE} not found in the ament index "
                       f"(AMENT_PREFIX_PATH={env['AMENT_PREFIX_PATH']}); "
                       f"install it with 'make install' or colcon") from None
    path = Path(prefix) / "lib" / PACKAGE / name
    if not os.access(path, os.X_OK):
        raise RunError(f"{path}: not an executable (is {PACKAGE} installed completely?)")
    return str(path)


def environment_for_children(env: dict) -> dict:
    """The children's environment: AMENT_PREFIX_PATH covers this interpreter's
    prefix (the venv, for a pip install) so the ament index finds the package."""
    env = dict(env)
    prefixes = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(prefixes)
    return env


_PR_SET_PDEATHSIG = 1


def _die_with_parent(signum: int, parent: int):
    """A ``preexec_fn``: the kernel sends ``signum`` when the parent dies; a
    parent already gone (between fork and this call) means exit at once."""
    libc = ctypes.CDLL(None, use_errno=True)

    def preexec():
        if libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) != 0 or os.getppid() != parent:
            os._exit(125)
    return preexec


class Child:
    """One node process with its log file; it dies when this process dies."""

    def __init__(self, name: str, argv: list, env: dict, log_dir: Path,
                 keep_fds=(), death_signal: int = signal.SIGKILL):
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, pass_fds=tuple(keep_fds),
                                     preexec_fn=_die_with_parent(death_signal, os.getpid()))

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def last_error(self) -> str:
        """The last error line it logged, or ""."""
        for line in reversed(self.log_path.read_text(errors="replace").splitlines()):
            if "ERROR" in line or "error" in line:
                return line.split("]: ", 1)[-1].strip()
        return ""

    def exit_text(self, code: int) -> str:
        """Why it ended, in one line: a signal by name, or its status and last error."""
        if code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            return f"{self.name} was killed by {name}"
        error = self.last_error()
        return f"{self.name} exited with status {code}" + (f": {error}" if error else "")


def run_processes(tree, out, params_path, env, progress, stop, view=None,
                  keep_fds=()) -> LoopOutcome:
    """``keep_fds``: descriptors every child inherits (the domain-id lock)."""
    env = environment_for_children(env)
    steps = experiment_configs(tree)[0].steps
    relays = transport_delay_configs(tree)
    executables = {name: find_executable(name, env)
                   for name in ("recorder", "controller", "reference", "plant",
                                *(["delay"] if relays else []))}
    ros_args = ["--ros-args", "--params-file", str(params_path)]
    children: dict[str, Child] = {}
    bar = Progress(progress, tree["plant"]["duration"])
    watch = _Watch(env, view) if progress or view is not None else None
    with tempfile.TemporaryDirectory(prefix="delayed_arm_logs-") as logs:
        try:
            # a parameter file, not -p: rcl reads -p values as YAML, so an --out
            # named 42 or true would reach the recorder as a number or a bool
            recorder_params = Path(logs) / "recorder.yaml"
            recorder_params.write_text(yaml.safe_dump({"recorder": {"ros__parameters": {
                "output": str(out), "config_file": str(params_path),
                "topics": recorded_topics(relays)}}}))
            for name in ("recorder", "controller", "reference", *relays, "plant"):
                if name in relays:      # a relay: the node ``delay`` under its name
                    argv = [executables["delay"], *ros_args, "-r", f"__node:={name}"]
                else:
                    argv = [executables[name], *ros_args, *remappings(relays, name)]
                if name == "recorder":
                    argv += ["--params-file", str(recorder_params)]
                children[name] = Child(
                    name, argv, env, Path(logs), keep_fds,
                    signal.SIGTERM if name == "recorder" else signal.SIGKILL)
            return _supervise(children, stop, bar, watch, steps)
        finally:
            for name in ("plant", "controller", "reference", *relays, "recorder"):
                if name in children:
                    children[name].stop()
            if watch is not None:
                watch.close()
            bar.close()


def _supervise(children, stop, bar, watch, steps) -> LoopOutcome:
    """Until every child has ended by itself: the plant at its end, the others
    on its /run_end (the recorder once it holds every announced message)."""
    plant = children["plant"]
    drain_deadline = None
    while True:
        if stop:
            return LoopOutcome(130, INTERRUPTED)
        if watch is not None:
            bar.update(watch.spin())
        else:
            time.sleep(0.05)
        codes = {name: child.proc.poll() for name, child in children.items()}
        code = codes["plant"]
        if code not in (None, 0):       # its error first: the others end with it
            return LoopOutcome(1, (plant.last_error() if code > 0 else "")
                               or plant.exit_text(code))
        for name, other in codes.items():
            if other not in (None, 0):          # the plant's own error, if it failed
                return LoopOutcome(1, plant.last_error() or children[name].exit_text(other),
                                   steps if code == 0 else None)
        if code is None:
            continue
        if all(other == 0 for other in codes.values()):
            return LoopOutcome(0, None, steps)
        drain_deadline = drain_deadline or time.monotonic() + DRAIN_TIMEOUT
        if time.monotonic() > drain_deadline:
            late = ", ".join(name for name, other in codes.items() if other is None)
            return LoopOutcome(1, f"{late}: not ended {DRAIN_TIMEOUT:g} s after the plant's "
                                  f"end", steps)


class _Watch:
    """A node of this process on the run's domain: /clock for the progress bar
    and, for ``--foxglove``, every loop topic handed to the live view."""

    def __init__(self, env, view=None):
        import rclpy
        from rclpy.context import Context

        from delayed_arm_sim.nodes.recorder_node import cdr_stamp_ns
        from delayed_arm_sim.ros.executor import make_executor
        from delayed_arm_sim.ros.qos import loop_qos
        from delayed_arm_sim.ros.wire import message_class

        self._rclpy = rclpy
        self.context = Context()
        with scoped_environ(env):        # the discovery range rcl reads at init
            rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]),
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("run_watch", context=self.context)
        self.sim_s = 0.0
        tap = view.tap if view is not None else None

        def callback(topic):
            def take(data):
                t_ns = cdr_stamp_ns(data)
                if topic == CLOCK:
                    self.sim_s = t_ns / 1e9
                if tap is not None:
                    tap(topic, data, t_ns)
            return take

        topics = LOOP_TOPICS if view is not None else {CLOCK: LOOP_TOPICS[CLOCK]}
        for topic, type_name in topics.items():
            self.node.create_subscription(message_class(type_name), topic, callback(topic),
                                          loop_qos(), raw=True)
        self.executor = make_executor([self.node], context=self.context)

    def spin(self) -> float:
        """Take messages for a moment (a timed spin of the EventsExecutor alone
        would not return while messages keep coming); the latest sim time."""
        from delayed_arm_sim.ros.executor import spin_until
        spin_until(self.executor, lambda: False, timeout_sec=0.05)
        return self.sim_s

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
