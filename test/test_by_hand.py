"""The README's "In a ROS 2 workspace" commands, run as a ROS user runs them.

The code block is read from README.md itself; each line is started as its
own process, its executable found through the ament index as ``ros2 run``
finds it (AMENT_PREFIX_PATH at the test venv), from a workspace whose
``src/delayed_arm_sim`` is this repository.  The loop nodes are started in
several orders, each once the one before has said it is ready, and each
must end by itself with its one end line.  Every short run's bag equals a
``delayed-arm run --processes`` of the same configuration message for
message (the run id aside), and so does its report; the full-length run in
the printed order reports docs/results/metrics.json.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

import experiment_helpers as eh

pytestmark = pytest.mark.processes

REPO = eh.REPO
PREFIX = "ros2 run delayed_arm_sim "
#: Wall seconds a node may take to end once the run has ended.
END_WAIT = 60.0
#: Per-run fields of metrics.json (the wall clock).
TIMING = ("wall_time", "real_time_factor")


def readme_commands() -> list[list[str]]:
    """The `ros2 run delayed_arm_sim ...` lines of the README's section, split
    as a shell splits them: [executable, args...]."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## In a ROS 2 workspace\n", 1)[1].split("\n## ", 1)[0]
    return [shlex.split(line.strip()[len(PREFIX):]) for line in section.splitlines()
            if line.strip().startswith(PREFIX)]


def node_lines(duration: str | None = None) -> dict[str, list[str]]:
    """The README's lines by executable (the first four are the run); with
    ``duration``, the plant's printed ``-p duration:=20.0`` replaced."""
    lines = {words[0] if words[0] != "delayed-arm" else words[1]: words
             for words in readme_commands()}
    assert list(lines)[:4] == ["recorder", "plant", "reference", "controller"], lines
    if duration is not None:
        plant = lines["plant"]
        i = plant.index("duration:=20.0")
        lines["plant"] = [*plant[:i], f"duration:={duration}", *plant[i + 1:]]
    return lines


def environment() -> dict:
    env = eh.cli_env()
    env["AMENT_PREFIX_PATH"] = str(REPO / ".venv")
    return env


def executable(name: str) -> str:
    """``ros2 run``'s lookup: <package prefix>/lib/delayed_arm_sim/<name>."""
    from ament_index_python.packages import get_package_prefix

    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = str(REPO / ".venv")
    try:
        return str(Path(get_package_prefix("delayed_arm_sim")) / "lib" / "delayed_arm_sim" / name)
    finally:
        if saved is None:
            os.environ.pop("AMENT_PREFIX_PATH")
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved


@pytest.fixture
def workspace(tmp_path):
    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    (ws / "src" / "delayed_arm_sim").symlink_to(REPO)
    return ws


#: An onlooker as `ros2 topic echo` is one: a volatile reliable reader (rclpy's
#: default QoS) of the plant's topics, started first and left running.
ONLOOKER = """
import rclpy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("onlooker")
seen = []
node.create_subscription(JointState, "/joint_states", seen.append, 10)
node.create_subscription(Clock, "/clock", seen.append, 10)
print("ready", flush=True)
rclpy.spin(node)
"""


class Terminals:
    """One process per command, each with its own log; every one is ended
    (killed if need be) when the test ends."""

    def __init__(self, ws: Path):
        self.ws, self.procs, self.logs = ws, {}, {}

    def start(self, name: str, argv: list[str]) -> None:
        log = self.ws / f"{name}.log"
        self.logs[name] = log
        with open(log, "wb") as out:
            self.procs[name] = subprocess.Popen(argv, cwd=self.ws, env=environment(),
                                                stdin=subprocess.DEVNULL, stdout=out,
                                                stderr=subprocess.STDOUT)

    def text(self, name: str) -> str:
        return self.logs[name].read_text(errors="replace")

    def start_node(self, words: list[str]) -> None:
        """A README line; returns once the node has said it is ready."""
        name = words[0]
        self.start(name, [executable(name), *words[1:]])
        eh.wait_for(lambda: "ready;" in self.text(name), f"{name}'s ready line",
                    self.procs[name], timeout=60)

    def start_onlooker(self) -> None:
        self.start("onlooker", [sys.executable, "-c", ONLOOKER])
        eh.wait_for(lambda: "ready" in self.text("onlooker"), "the onlooker",
                    self.procs["onlooker"], timeout=60)

    def wait_end(self, name: str, timeout: float) -> int:
        try:
            return self.procs[name].wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{name} did not end by itself:\n{self.text(name)}") from None

    def close(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)


def run_by_hand(ws: Path, order, duration: str | None) -> Path:
    """The run's nodes started in ``order`` (README lines; "onlooker" is the
    extra subscriber), each after the previous one is ready; every loop node
    must end by itself with status 0 and its end line."""
    lines = node_lines(duration)
    terminals = Terminals(ws)
    try:
        for name in order:
            if name == "onlooker":
                terminals.start_onlooker()
            else:
                terminals.start_node(lines[name])
        timeout = END_WAIT + (60 * float(duration or 20.0))
        for name in ("plant", "reference", "controller", "recorder"):
            code = terminals.wait_end(name, timeout)
            log = terminals.text(name)
            assert code == 0, f"{name} exited {code}:\n{log}"
            assert "Traceback" not in log, log
        assert "end published on /run_end" in terminals.text("plant")
        for name in ("reference", "controller"):
            assert "end of the run (plant: finished:" in terminals.text(name)
        assert re.search(r"recorded \d+ messages to .*; complete", terminals.text("recorder"))
        if "onlooker" in order:
            assert terminals.procs["onlooker"].poll() is None     # it looked on throughout
    finally:
        terminals.close()
    bag = ws / lines["recorder"][lines["recorder"].index("output:=my_run")].split(":=")[1]
    return bag


def report_as_printed(ws: Path) -> dict:
    """The README's report line, as printed; its metrics.json."""
    (words,) = [w for w in readme_commands() if w[0] == "delayed-arm"]
    done = subprocess.run([executable("delayed-arm"), *words[1:]], cwd=ws, env=environment(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads((ws / "my_run" / "metrics.json").read_text())


def messages(bag: Path) -> dict:
    """{topic: [(log time, fields...)]} through rosbags, header.frame_id (the
    run id) left out, in log-time order."""
    def fields(msg):
        if hasattr(msg, "clock"):
            return (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec,)
        head = eh.stamp_ns(msg)
        if hasattr(msg, "points"):
            return (head, tuple(msg.joint_names), tuple(
                (p.time_from_start.sec, p.time_from_start.nanosec, p.positions.tolist(),
                 p.velocities.tolist(), p.accelerations.tolist()) for p in msg.points))
        return (head, tuple(msg.name), msg.position.tolist(), msg.velocity.tolist(),
                msg.effort.tolist())

    return {topic: sorted((t, *fields(m)) for t, m in found)
            for topic, (_, found) in eh.read_with_rosbags(bag).items()}


@pytest.fixture(scope="module")
def processes_run(tmp_path_factory):
    """``delayed-arm run --processes`` of config/paper.yaml, 0.2 s."""
    out = tmp_path_factory.mktemp("processes") / "run"
    done = eh.run_cli("run", "--processes", "--config", REPO / "config" / "paper.yaml",
                      "--duration", "0.2", "--out", out, "--no-progress", timeout=300)
    assert done.returncode == 0, done.stderr
    return out, messages(out), json.loads((out / "metrics.json").read_text())


def same_metrics(a: dict, b: dict) -> None:
    assert {k: v for k, v in a.items() if k not in TIMING} == \
        {k: v for k, v in b.items() if k not in TIMING}


ORDERS = {
    "recorder first": ("recorder", "controller", "reference", "plant"),
    "controller last": ("recorder", "reference", "plant", "controller"),
    "reference last": ("plant", "controller", "recorder", "reference"),
    "an onlooker first": ("onlooker", "controller", "plant", "recorder", "reference"),
}


@pytest.mark.parametrize("order", ORDERS.values(), ids=ORDERS.keys())
def test_the_readme_commands_in_any_order_make_the_bag_of_a_processes_run(
        workspace, processes_run, order):
    _, expected, expected_metrics = processes_run
    bag = run_by_hand(workspace, order, duration="0.2")
    got = messages(bag)
    assert got.keys() == expected.keys()
    for topic in expected:
        assert len(got[topic]) == len(expected[topic]), topic
        assert got[topic] == expected[topic], topic
    assert len(got["/effort_command"]) == 1000
    same_metrics(report_as_printed(workspace), expected_metrics)


def test_the_readme_commands_as_printed_reproduce_the_papers_results(workspace):
    bag = run_by_hand(workspace, ("recorder", "plant", "reference", "controller"), None)
    assert len(messages(bag)["/effort_command"]) == 100_000
    paper = json.loads((REPO / "docs" / "results" / "metrics.json").read_text())
    same_metrics(report_as_printed(workspace), paper)
    # and the player line replays it: started and stopped here (it paces 40 s)
    (player,) = [w for w in readme_commands() if w[0] == "player"]
    terminals = Terminals(workspace)
    try:
        terminals.start("player", [executable("player"), *player[1:]])
        time.sleep(5)
        assert terminals.procs["player"].poll() is None, terminals.text("player")
    finally:
        terminals.close()
