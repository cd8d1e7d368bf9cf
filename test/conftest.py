"""Every test process talks DDS only on this host, in a domain of its own; the
programs its tests start never inherit an ignored SIGINT (SIGHUP, SIGQUIT,
SIGTERM); and every test is held to the tier its markers declare (pytest.ini)."""

import _posixsubprocess
import os
import shutil
import signal
import sys

from delayed_arm_sim.ros.isolation import claim_domain_id

_CLAIM = claim_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(_CLAIM.domain_id)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("MPLBACKEND", "Agg")


def _ignore(signum, frame):
    """Ignores the signal as SIG_IGN does, but as a handler: exec resets a handled
    signal to its default in the child, where it inherits an ignored one."""


# A suite started as a background job (the shell ignores SIGINT and SIGQUIT)
# or under nohup (SIGHUP) would pass the ignoring on to every program a test
# starts, and a test that interrupts one would see it run on.
for _signum in (signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM):
    if signal.getsignal(_signum) is signal.SIG_IGN:
        signal.signal(_signum, _ignore)


import pytest  # noqa: E402
import rclpy.context  # noqa: E402

from ros_node_helpers import Harness  # noqa: E402

# ------------------------------------------------------------------ the tiers
#
# A test that creates an rclpy context must be marked `ros`; one that starts
# a program of this package's environment (a command line naming .venv or
# this Python: `delayed-arm`, the node executables, a Python child, a Dask
# worker) or forks must be marked `processes` (or `packaging`).  The check
# runs in every tier, so a missing marker fails `make test` as well.

_VENV = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".venv", "")
_running = None              # the test being set up, run or torn down
_undeclared: list = []       # what it did that its markers do not declare


def _require(marks: tuple, what: str) -> None:
    if _running is not None and not any(_running.get_closest_marker(m) for m in marks):
        _undeclared.append(f"{_running.nodeid} {what} but is not marked {marks[0]} "
                           f"(pytest.ini)")


def _check_command(program, argv) -> None:
    words = [os.fsdecode(word) for word in (program, *argv)]
    words[0] = os.path.abspath(shutil.which(words[0]) or words[0])
    if any(_VENV in word or word == sys.executable for word in words):
        _require(("processes", "packaging"), f"starts {' '.join(words[1:])[:120]}")


def _audit(event: str, args: tuple) -> None:
    if event in ("subprocess.Popen", "os.posix_spawn"):     # (program, argv, ...)
        _check_command(args[0], args[1])
    elif event == "os.fork":
        _require(("processes",), "forks")


# multiprocessing's spawn starts its child through fork_exec, raising no audit event
_fork_exec = _posixsubprocess.fork_exec


def _checked_fork_exec(argv, *args):
    _check_command(argv[0], argv)
    return _fork_exec(argv, *args)


_posixsubprocess.fork_exec = _checked_fork_exec
sys.addaudithook(_audit)
_context_init = rclpy.context.Context.init


def _checked_context_init(self, *args, **kwargs):
    _require(("ros",), "creates an rclpy context")
    return _context_init(self, *args, **kwargs)


rclpy.context.Context.init = _checked_context_init


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    global _running
    _running = item
    try:
        return (yield)
    finally:
        _running = None
        _undeclared.clear()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """A phase that passed having done something undeclared fails, naming it
    (the test itself ran as usual: nothing was refused)."""
    report = yield
    if report.passed and _undeclared:
        report.outcome = "failed"
        report.longrepr = "\n".join(dict.fromkeys(_undeclared))
        _undeclared.clear()
    return report


# ------------------------------------------------------------------ fixtures


def _harness():
    harness = Harness()
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def h():
    """A private rclpy context with the project's executor, closed whatever happens."""
    yield from _harness()


@pytest.fixture(scope="module")
def module_h():
    """The same, shared by a module's tests (for many cheap constructions)."""
    yield from _harness()
