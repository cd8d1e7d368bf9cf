"""Keeping each run's DDS traffic to itself and to this host.

A run claims a ROS domain id no other run on this machine holds, by taking an
exclusive ``flock`` on a per-id lock file; the lock lasts as long as the open
file, so a crashed run frees its id.  Discovery stays on this host unless the
user opens it: a simulated controller must never command a real arm on the lab
network by accident.  No ROS import: the environment is set before rclpy starts.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

#: Domain ids whose DDS ports stay clear of Linux's ephemeral range.
DOMAIN_IDS = range(1, 102)
LOCK_DIR = Path(tempfile.gettempdir()) / f"delayed_arm_sim-domains-{os.getuid()}"


class DomainClaim:
    """An exclusively held ROS domain id; ``release()`` (or exit) frees it."""

    def __init__(self, domain_id: int, handle):
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def claim_domain_id(start: int | None = None) -> DomainClaim:
    """Hold the first free domain id, searching from ``start`` (default: by pid)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(DOMAIN_IDS)
    first = (os.getpid() if start is None else start) % len(ids)
    for domain_id in ids[first:] + ids[:first]:
        handle = open(LOCK_DIR / f"{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return DomainClaim(domain_id, handle)
    raise RuntimeError(f"no free ROS domain id in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1}")


def ros_environment(domain_id: int, open_network: bool = False, base=None) -> dict:
    """An environment for ROS processes of one run."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if open_network else "LOCALHOST"
    if not open_network:
        env.pop("ROS_STATIC_PEERS", None)
    return env
