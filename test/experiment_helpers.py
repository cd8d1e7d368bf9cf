"""Shared plumbing of the end-to-end experiment tests (test_experiment.py, test_run_cli.py,
test_faults.py).

The installed ``delayed-arm`` command as a subprocess, the child processes of
a PID (to check that none outlives a run), and a bag read back with the
independent reader (``rosbags``' ``AnyReader``).  The expected values are the
hand-known ones of docs/INTERFACES.md and docs/MODEL.md: T_s = 0.2 ms, diagnostics on
every 5th sample.
"""

from __future__ import annotations

import os
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DELAYED_ARM = REPO / ".venv" / "bin" / "delayed-arm"
EXECUTABLES_DIR = REPO / ".venv" / "lib" / "delayed_arm_sim"

#: T_s of the paper scenario (docs/MODEL.md), in ns.
T_S_NS = 200_000
#: The controller's default ``diagnostics_every``.
DIAGNOSTICS_EVERY = 5

EXPECTED_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/reference": "trajectory_msgs/msg/JointTrajectory",
    "/effort_command": "sensor_msgs/msg/JointState",
    "/controller/diagnostics": "sensor_msgs/msg/JointState",
}


def steps_of(duration_s: float) -> int:
    """duration / T_s, by hand."""
    return round(duration_s * 1e9 / T_S_NS)


def diagnostics_of(steps: int) -> int:
    """ceil(steps / diagnostics_every)."""
    return -(-steps // DIAGNOSTICS_EVERY)


# --------------------------------------------------------------- the command


def cli_env() -> dict:
    """The test's environment (conftest's private domain, localhost discovery)."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)          # the installed copy, as a user runs it
    return env


def run_cli(*args, timeout: float = 120.0, cwd=None) -> subprocess.CompletedProcess:
    """``delayed-arm ARGS`` to completion, output captured as text."""
    return subprocess.run([str(DELAYED_ARM), *map(str, args)], env=cli_env(),
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


def start_cli(*args, cwd=None) -> subprocess.Popen:
    """``delayed-arm ARGS`` started, output captured as text (stop it with ``stop``)."""
    return subprocess.Popen([str(DELAYED_ARM), *map(str, args)], env=cli_env(),
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd)


def kill_all(proc: subprocess.Popen, descendants=()) -> None:
    """Kill ``proc`` and any recorded descendant still alive (cleanup, never a test step)."""
    if proc.poll() is None:
        proc.kill()
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pass
    for process in descendants:
        if process.alive():
            try:
                os.kill(process.pid, 9)
            except ProcessLookupError:
                pass


def one_line(stderr: str, prefix: str = "delayed-arm run: ") -> str:
    """The single line of ``stderr`` (asserting there is exactly one and no traceback)."""
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{stderr}"
    assert lines[0].startswith(prefix), lines[0]
    return lines[0]


# ------------------------------------------------------------ child processes


class ProcessId:
    """A PID with its start time (so a reused PID is not taken for the same process)."""

    def __init__(self, pid: int):
        self.pid = pid
        self.start = _start_time(pid)
        try:
            raw = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            raw = b""
        self.argv = [a.decode(errors="replace") for a in raw.split(b"\0") if a]
        self.cmdline = " ".join(self.argv)

    def alive(self) -> bool:
        """Still running (a zombie counts as gone: it has ended, only not yet reaped)."""
        if self.start is None or _start_time(self.pid) != self.start:
            return False
        try:
            stat = Path(f"/proc/{self.pid}/stat").read_text()
        except OSError:
            return False
        return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")

    def __repr__(self):
        return f"<pid {self.pid}: {self.cmdline}>"


def _start_time(pid: int):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])     # field 22: starttime


def node_executable(process: ProcessId) -> str | None:
    """The name of the installed node executable ``process`` runs, if it runs one."""
    for arg in process.argv:
        path = Path(arg)
        if path.parent == EXECUTABLES_DIR:
            return path.name
    return None


def descendants(pid: int) -> list[ProcessId]:
    """Every live descendant of ``pid`` (children of all its threads, recursively)."""
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        for children in Path(f"/proc/{parent}/task").glob("*/children"):
            try:
                pids = [int(p) for p in children.read_text().split()]
            except OSError:
                continue
            for child in pids:
                if child not in (p.pid for p in found):
                    found.append(ProcessId(child))
                    todo.append(child)
    return found


def wait_for(condition, what: str, proc: subprocess.Popen | None = None,
             timeout: float = 60.0) -> None:
    """Poll ``condition()`` until it holds; fail naming ``what`` once ``timeout``
    wall s have passed, or as soon as ``proc`` has ended."""
    deadline = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the command ended before {what}: {proc.communicate()}")
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} after {timeout} s")
        time.sleep(0.005)


def has_loaded(pid: int, library: str) -> bool:
    """Whether process ``pid`` has mapped a shared library whose path holds ``library``."""
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def open_files(pid: int) -> list[Path]:
    """The files process ``pid`` has open (/proc/PID/fd)."""
    found = []
    for fd in Path(f"/proc/{pid}/fd").glob("*"):
        try:
            found.append(Path(os.readlink(fd)))
        except OSError:
            continue
    return found


def wait_for_recording(out: Path, proc: subprocess.Popen, timeout: float = 40.0) -> Path:
    """Wait until the run in ``out`` has an .mcap that has grown twice since first
    seen: the /reference history can come before the first step (a channel record
    of its own), what grows after it comes from the loop."""
    deadline = time.monotonic() + timeout
    sizes = []
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"the run ended early: {proc.communicate()}"
        files = list(out.glob("*.mcap")) if out.is_dir() else []
        if files:
            size = files[0].stat().st_size
            if not sizes or size > sizes[-1]:
                sizes.append(size)
            if len(sizes) > 2:
                return files[0]
        time.sleep(0.1)
    raise AssertionError(f"no growing .mcap in {out} after {timeout} s")


@contextmanager
def recording_run(out: Path, *args):
    """``delayed-arm run --duration 60 --out OUT --no-progress ARGS``, once its bag
    grows: (the process, its descendants then); whatever of them is still alive
    on leaving is killed (``kill_all``)."""
    proc = start_cli("run", "--duration", "60", "--out", out, "--no-progress", *args)
    children = []
    try:
        wait_for_recording(out, proc)
        children = descendants(proc.pid)
        yield proc, children
    finally:
        kill_all(proc, children)


# ------------------------------------------------------ the independent reader


def read_with_rosbags(bag_dir: Path) -> dict:
    """{topic: (type, [(log time ns, deserialized message), ...])} through rosbags."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    topics: dict = {}
    with AnyReader([Path(bag_dir)], default_typestore=typestore) as reader:
        for connection in reader.connections:
            topics.setdefault(connection.topic, (connection.msgtype, []))
        for connection, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            topics[connection.topic][1].append((log_time, msg))
    return topics


def raw_messages(bag_dir: Path, topics) -> dict:
    """{topic: [CDR bytes, ...]} in log-time order, through the mcap library."""
    from mcap.reader import make_reader

    found = {topic: [] for topic in topics}
    (mcap_path,) = Path(bag_dir).glob("*.mcap")
    with open(mcap_path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(topics=list(found)):
            found[channel.topic].append(bytes(message.data))
    return found


def run_id_of(bag_dir: Path) -> str:
    """The run id a run wrote into its ``params.yaml`` (``/**.run_id``)."""
    import yaml

    params = yaml.safe_load((Path(bag_dir) / "params.yaml").read_text())
    return params["/**"]["ros__parameters"]["run_id"]


def loop_messages(bag_dir: Path, topics) -> dict:
    """``raw_messages`` with the run id blanked out of each header.frame_id, having
    checked that every message carries it: what two runs of one loop, each with
    its own run id, must share byte for byte.  CDR_LE: header.frame_id follows the
    8-byte stamp, as uint32 length (with the NUL), the text, a NUL."""
    run_id = run_id_of(bag_dir).encode()
    frame = (len(run_id) + 1).to_bytes(4, "little") + run_id + b"\x00"
    out = {}
    for topic, datas in raw_messages(bag_dir, topics).items():
        for k, data in enumerate(datas):
            assert data[12:12 + len(frame)] == frame, (bag_dir, topic, k)
        out[topic] = [d[:16] + b"*" * len(run_id) + d[16 + len(run_id):] for d in datas]
    return out


def stamp_ns(msg) -> int:
    """header.stamp of a rosbags-deserialized message, in ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def environ_of(pid: int) -> dict:
    """The environment a running process was started with (``/proc/PID/environ``)."""
    raw = Path(f"/proc/{pid}/environ").read_bytes()
    return dict(item.split("=", 1) for item in raw.decode(errors="replace").split("\0")
                if "=" in item)


def domain_of(pid: int, timeout: float = 10.0) -> int:
    """The ROS_DOMAIN_ID a node process runs on; read again while the process is
    still exec'ing (the wheels' .pth re-executes the interpreter once), when its
    /proc environ can read empty."""
    deadline = time.monotonic() + timeout
    while "ROS_DOMAIN_ID" not in (env := environ_of(pid)):
        assert time.monotonic() < deadline, f"process {pid} has no ROS_DOMAIN_ID: {env}"
        time.sleep(0.05)
    return int(env["ROS_DOMAIN_ID"])
