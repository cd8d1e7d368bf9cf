"""Keeping each run's DDS traffic to itself and to this host.

A run claims a ROS domain id no other run on this machine holds, by taking an
exclusive ``flock`` on a per-id lock file; the lock lasts as long as the open
file, so a crashed run frees its id once none of its processes lives.
Discovery stays on this host unless the user opens it: a simulated controller
must never command a real arm on the lab network by accident.  No ROS import: the environment is set before rclpy starts.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import stat
import tempfile
from pathlib import Path

#: Domain ids whose DDS ports stay clear of Linux's ephemeral range.
DOMAIN_IDS = range(1, 102)
LOCK_DIR = Path(tempfile.gettempdir()) / f"delayed_arm_sim-domains-{os.getuid()}"


class DomainClaim:
    """An exclusively held ROS domain id; ``release()`` (or exit) frees it.

    The lock is on the open file: a child process that inherits ``fileno()``
    (``pass_fds``) holds the id with it, so an id is never free while anything
    of the run that claimed it still lives.
    """

    def __init__(self, domain_id: int, fd: int):
        self.domain_id = domain_id
        self._fd = fd

    def fileno(self) -> int:
        return self._fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def lock_directory(path: Path = None) -> Path:
    """The lock directory, created 0700 (and made 0700 if it is ours); refused
    unless it is a real directory of this user (another user could otherwise
    plant symlinks in it, or hold every id)."""
    path = LOCK_DIR if path is None else Path(path)
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise RuntimeError(f"{path}: is not a directory (a symlink?); remove it")
    if st.st_uid != os.getuid():
        raise RuntimeError(f"{path}: belongs to uid {st.st_uid}, not to this user; remove it")
    if st.st_mode & 0o077:                  # ours, made with a looser mode
        os.chmod(path, 0o700, follow_symlinks=False)
    return path


def claim_domain_id(start: int | None = None, directory: Path = None) -> DomainClaim:
    """Hold the first free domain id, searching from ``start`` (default: by pid)."""
    directory = lock_directory(directory)
    ids = list(DOMAIN_IDS)
    first = (os.getpid() if start is None else start) % len(ids)
    for domain_id in ids[first:] + ids[:first]:
        path = directory / f"{domain_id}.lock"
        try:                                # never through a symlink, never truncated
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise RuntimeError(f"{path}: is a symlink; remove it") from None
            raise
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        return DomainClaim(domain_id, fd)
    raise RuntimeError(f"no free ROS domain id in {DOMAIN_IDS.start}..{DOMAIN_IDS.stop - 1}")


def ros_environment(domain_id: int, open_network: bool = False, base=None) -> dict:
    """An environment for ROS processes of one run."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if open_network else "LOCALHOST"
    if not open_network:
        env.pop("ROS_STATIC_PEERS", None)
    return env


@contextlib.contextmanager
def scoped_environ(env: dict, names=("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS")):
    """``os.environ[name]`` as in ``env`` (absent where ``env`` lacks it) for each
    name, for the block only: rcl and ament_index read the process environment
    when a context starts or a package is looked up, and a caller that uses this
    package as a library (the bench runs many runs) keeps its own."""
    saved = {name: os.environ.get(name) for name in names}
    try:
        for name in names:
            if env.get(name) is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = env[name]
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
