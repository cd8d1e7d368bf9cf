"""Every test process talks DDS only on this host, in a domain of its own."""

import os

from delayed_arm_sim.ros.isolation import claim_domain_id

_CLAIM = claim_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(_CLAIM.domain_id)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.setdefault("MPLBACKEND", "Agg")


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
