"""End to end: ``delayed-arm run`` in its three modes, its bag, report, replay (issues 4, 6).

Each run costs seconds, so every mode runs once per module (2 s of simulated
time, 10 000 lockstep steps) and the assertions share it.  What a run left is
checked against hand-known values (steps = duration / T_s, T_s = 0.2 ms;
diagnostics on every 5th sample) and read back with independent readers:
``rosbags``' AnyReader for the messages, the ``mcap`` library for encodings
and for what complete chunks of a cut file hold.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from adaptive_nn_controller.controller_node import ControllerNode
from delayed_arm_sim.report.report import report
from delayed_arm_sim.run.command import RunOptions, run
from delayed_arm_sim.nodes.player_node import Player
from delayed_arm_sim.ros.executor import make_executor
from delayed_arm_sim.ros.qos import loop_qos

sys.path.insert(0, str(Path(__file__).parent))
import experiment_helpers as eh  # noqa: E402
from ros_node_helpers import Harness  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.processes]

DURATION = 2.0
STEPS = eh.steps_of(DURATION)                # 10 000
REPLAY_DURATION = 0.4                        # 2 000 steps, replayed at half speed
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PNG_NAMES = {"fig1_tracking.png", "fig2_states.png", "fig3_control.png",
             "fig4_tracking_error.png", "fig5_diagnostics.png"}
#: Metrics that depend on the machine, not on the run.
TIMING_KEYS = {"wall_time", "real_time_factor"}


class Run(NamedTuple):
    out: Path
    code: int
    metrics: dict


def _run(tmp_path_factory, name, duration=DURATION, **options) -> Run:
    out = tmp_path_factory.mktemp(name) / "run"
    code = run(RunOptions(duration=duration, out=out, progress=False, **options))
    metrics_file = out / "metrics.json"
    metrics = json.loads(metrics_file.read_text()) if metrics_file.exists() else {}
    return Run(out, code, metrics)


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    return _run(tmp_path_factory, "in_process")


@pytest.fixture(scope="module")
def processes(tmp_path_factory):
    return _run(tmp_path_factory, "processes", processes=True)


@pytest.fixture(scope="module")
def headless(tmp_path_factory):
    return _run(tmp_path_factory, "headless", headless=True)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    return _run(tmp_path_factory, "short", duration=REPLAY_DURATION)


@pytest.fixture(scope="module")
def in_process_bag(in_process):
    """The in-process run's bag through rosbags (read once)."""
    assert in_process.code == 0
    return eh.read_with_rosbags(in_process.out)


# ------------------------------------------------------------ the in-process run


def test_run_exits_0_and_leaves_the_bag_metrics_params_and_figures(in_process):
    assert in_process.code == 0
    names = {p.name for p in in_process.out.iterdir()}
    mcaps = [n for n in names if n.endswith(".mcap")]
    assert len(mcaps) == 1, names
    assert names == {"metadata.yaml", mcaps[0], "metrics.json", "params.yaml"} | PNG_NAMES
    for name in PNG_NAMES:
        assert (in_process.out / name).read_bytes()[:8] == PNG_MAGIC, name


def test_bag_encodings_are_rosbag2s(in_process):
    """Schema encoding ros2msg, message encoding cdr (the mcap library's own reader)."""
    from mcap.reader import make_reader

    (mcap_path,) = in_process.out.glob("*.mcap")
    with open(mcap_path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert {c.topic: summary.schemas[c.schema_id].name
            for c in summary.channels.values()} == eh.EXPECTED_TYPES


def test_rosbags_reads_types_and_counts(in_process_bag):
    assert {topic: msgtype for topic, (msgtype, _) in in_process_bag.items()} == \
        eh.EXPECTED_TYPES
    counts = {topic: len(messages) for topic, (_, messages) in in_process_bag.items()}
    assert counts["/joint_states"] == STEPS
    assert counts["/effort_command"] == STEPS
    assert counts["/controller/diagnostics"] == eh.diagnostics_of(STEPS)
    assert counts["/clock"] >= DURATION * 1000            # at least 1 kHz of simulated time


@pytest.mark.parametrize("topic", ["/joint_states", "/effort_command"])
def test_lockstep_stamps_are_k_times_T_s_in_order(in_process_bag, topic):
    messages = in_process_bag[topic][1]
    grid = [k * eh.T_S_NS for k in range(STEPS)]
    assert [eh.stamp_ns(m) for _, m in messages] == grid
    assert [log_time for log_time, _ in messages] == grid       # log time = stamp


def test_diagnostics_are_on_every_fifth_sample(in_process_bag):
    stamps = [eh.stamp_ns(m) for _, m in in_process_bag["/controller/diagnostics"][1]]
    assert stamps == [k * eh.T_S_NS for k in range(0, STEPS, eh.DIAGNOSTICS_EVERY)]


def test_reference_covers_every_step(in_process_bag):
    covered = set()
    for _, msg in in_process_bag["/reference"][1]:
        for point in msg.points:
            covered.add(eh.stamp_ns(msg) + point.time_from_start.sec * 10**9
                        + point.time_from_start.nanosec)
    assert {k * eh.T_S_NS for k in range(STEPS)} <= covered


def test_metrics_agree_with_the_bag_read_independently(in_process, in_process_bag):
    """rms/max tracking error (second half) and max |u| from rosbags' messages."""
    m = in_process.metrics
    for key in ("rms_tracking_error", "max_tracking_error", "max_abs_effort",
                "max_abs_effort_after_1s", "steps", "sim_duration", "wall_time",
                "real_time_factor"):
        assert key in m, key
    assert m["steps"] == STEPS
    assert m["sim_duration"] == pytest.approx(DURATION, abs=1e-12)
    assert m["wall_time"] > 0 and m["real_time_factor"] > 0

    y_r = {}
    for _, msg in in_process_bag["/reference"][1]:
        for point in msg.points:
            t = (eh.stamp_ns(msg) + point.time_from_start.sec * 10**9
                 + point.time_from_start.nanosec)
            y_r[t] = tuple(point.positions)
    states = in_process_bag["/joint_states"][1]
    t = np.array([eh.stamp_ns(s) for _, s in states]) / 1e9
    e = np.array([np.subtract(s.position, y_r[eh.stamp_ns(s)]) for _, s in states])
    second_half = t >= t[-1] / 2
    norms = np.hypot(e[second_half, 0], e[second_half, 1])
    assert m["rms_tracking_error"] == pytest.approx(math.sqrt(np.mean(norms ** 2)), rel=1e-9)
    assert m["max_tracking_error"] == pytest.approx(norms.max(), rel=1e-12)

    efforts = in_process_bag["/effort_command"][1]
    t_u = np.array([eh.stamp_ns(u) for _, u in efforts]) / 1e9
    u = np.abs(np.array([u.effort for _, u in efforts]))
    assert m["max_abs_effort"] == u.max()
    assert m["max_abs_effort_after_1s"] == u[t_u >= 1.0].max()


def test_report_on_the_bag_reproduces_metrics_json(in_process, tmp_path):
    report(in_process.out, tmp_path / "again")
    again = json.loads((tmp_path / "again" / "metrics.json").read_text())
    assert again == in_process.metrics
    assert {p.name for p in (tmp_path / "again").iterdir()} == {"metrics.json"} | PNG_NAMES


# ---------------------------------------------------- the same run, other modes


def _differences(a: dict, b: dict, ignore=TIMING_KEYS) -> dict:
    keys = (set(a) | set(b)) - set(ignore)
    return {k: (a.get(k, "<missing>"), b.get(k, "<missing>"))
            for k in sorted(keys) if a.get(k, "<missing>") != b.get(k, "<missing>")}


@pytest.mark.parametrize("mode", ["processes", "headless"])
def test_every_mode_records_the_same_loop_bit_for_bit(request, in_process, mode):
    """The lockstep trajectory itself: /joint_states and /effort_command, byte for byte
    (but for the run id each run writes into header.frame_id)."""
    other = request.getfixturevalue(mode)
    assert other.code == 0
    topics = ("/joint_states", "/effort_command")
    ours, theirs = eh.loop_messages(in_process.out, topics), eh.loop_messages(other.out, topics)
    for topic in ours:
        assert len(theirs[topic]) == len(ours[topic]) == STEPS, topic
        first = next((k for k, (a, b) in enumerate(zip(ours[topic], theirs[topic])) if a != b),
                     None)
        assert first is None, f"{topic}: message {first} differs"


def test_processes_gives_the_same_metrics(in_process, processes):
    assert processes.code == 0
    assert _differences(in_process.metrics, processes.metrics) == {}


def test_headless_gives_the_same_metrics(in_process, headless):
    assert headless.code == 0
    assert _differences(in_process.metrics, headless.metrics) == {}


# --------------------------------------------------------------- replay


class ParamsHarness(Harness):
    """A Harness whose context starts with ``--params-file``: the run's parameters."""

    def __init__(self, params_file: Path):
        self.context = rclpy.Context()
        rclpy.init(args=["--ros-args", "--params-file", str(params_file)], context=self.context)
        self.executor = make_executor(context=self.context)
        self.nodes = []
        self.probe = self.add(Node("probe", context=self.context))


def test_replay_into_a_fresh_controller_reproduces_the_efforts(short_run):
    """How a user regression-tests a controller: play /joint_states and /reference of
    an old run into it, and compare its /effort_command with the recorded one."""
    assert short_run.code == 0
    steps = eh.steps_of(REPLAY_DURATION)
    recorded_raw = eh.raw_messages(short_run.out, ("/effort_command", "/controller/diagnostics"))
    assert len(recorded_raw["/effort_command"]) == steps

    h = ParamsHarness(short_run.out / "params.yaml")
    thread = None
    try:
        h.add(ControllerNode(context=h.context))
        efforts, diagnostics, stand_in = [], [], []
        # the run's controller waited for its loop partner and one recorder on
        # /effort_command and for the recorder on /controller/diagnostics
        # (expected_recorders: 1 in params.yaml): the probe stands in for them.
        for topic, sink in (("/effort_command", efforts), ("/effort_command", stand_in),
                            ("/controller/diagnostics", diagnostics)):
            h.probe.create_subscription(JointState, topic,
                                        lambda data, s=sink: s.append(bytes(data)),
                                        loop_qos(), raw=True)
        player = h.add(Player(bag=str(short_run.out), rate=0.5,
                              topics=["/joint_states", "/reference"],
                              wait_for_subscribers=1, context=h.context))
        thread = threading.Thread(target=player.run)
        thread.start()
        h.spin_until(lambda: len(efforts) >= steps
                     and len(diagnostics) >= eh.diagnostics_of(steps),
                     "the replayed run's efforts", timeout=30)
        thread.join(timeout=10)
    finally:
        if thread is not None and thread.is_alive():
            h.context.try_shutdown()              # ends the player's loop
            thread.join(timeout=10)
        h.close()
    assert len(efforts) == steps
    first_diff = next((k for k, (a, b) in enumerate(zip(efforts, recorded_raw["/effort_command"]))
                       if a != b), None)
    if first_diff is not None:
        recorded, replayed = (deserialize_message(data, JointState) for data in
                              (recorded_raw["/effort_command"][first_diff], efforts[first_diff]))
        pytest.fail(f"effort {first_diff} differs: recorded {list(recorded.effort)}, "
                    f"replayed {list(replayed.effort)}")
    assert efforts == recorded_raw["/effort_command"]
    assert diagnostics == recorded_raw["/controller/diagnostics"]


# --------------------------------------------------------------- a truncated bag


def _messages_in_complete_chunks(path: Path) -> int:
    """What the mcap library's stream reader yields before the cut."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    count = 0
    with open(path, "rb") as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    count += 1
        except EndOfFile:                      # the cut
            pass
    return count


def test_truncated_bag_gives_one_line_with_the_count(in_process, tmp_path):
    (mcap_path,) = in_process.out.glob("*.mcap")
    cut = tmp_path / "cut"
    cut.mkdir()
    shutil.copyfile(in_process.out / "metadata.yaml", cut / "metadata.yaml")
    data = mcap_path.read_bytes()
    (cut / mcap_path.name).write_bytes(data[: len(data) // 2])
    recovered = _messages_in_complete_chunks(cut / mcap_path.name)
    assert 0 < recovered < sum(in_process.metrics["topic_counts"].values())

    result = eh.run_cli("report", cut, timeout=60)
    assert result.returncode != 0
    line = eh.one_line(result.stderr, "delayed-arm report: ")
    assert "truncated" in line
    assert f"recovered {recovered} messages" in line, line
    assert not (cut / "metrics.json").exists()


def test_installed_command_is_the_one_tested():
    """The executables the --processes and CLI tests start exist (make install ran)."""
    assert eh.DELAYED_ARM.is_file()
    for name in ("plant", "reference", "controller", "recorder", "player"):
        assert (eh.EXECUTABLES_DIR / name).is_file(), name
    result = subprocess.run([str(eh.DELAYED_ARM), "--help"], capture_output=True, text=True,
                            timeout=30, env=eh.cli_env())
    assert result.returncode == 0 and "run" in result.stdout
