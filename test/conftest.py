"""Every test process talks DDS only on this host, in a domain of its own; the
programs its tests start never inherit an ignored SIGINT (SIGHUP, SIGQUIT,
SIGTERM)."""

import os
import signal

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

from ros_node_helpers import Harness  # noqa: E402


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
