"""The ``recorder`` node on real rclpy/DDS (issue 6).

In-process: a probe publishes stamped messages, the recorder writes their
bytes with log time = stamp, and the finished bag is read back with rosbags.
As a process: SIGTERM must leave a finished, readable bag.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA, open_bag
from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim.nodes.recorder_node import STOP_GRACE, Recorder, cdr_stamp_ns
from delayed_arm_sim.interface.topics import CLOCK, DIAGNOSTICS, EFFORT_COMMAND, JOINT_STATES
from ros_node_helpers import set_stamp


T_S = 200_000
REPO = Path(__file__).resolve().parents[1]


def joint_state(t_ns, k):
    msg = JointState()
    set_stamp(msg.header.stamp, t_ns)
    msg.name = ["joint1", "joint2"]
    msg.position = [float(k), -float(k)]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    return msg


def test_stamp_is_read_from_either_byte_order():
    little = serialize_message(joint_state(3 * 10**9 + 5, 0))
    assert little[:2] == b"\x00\x01"
    assert cdr_stamp_ns(little) == 3_000_000_005
    # CDR_BE: encapsulation 00 00, then big-endian int32 sec and uint32 nanosec.
    big = b"\x00\x00\x00\x00" + (3).to_bytes(4, "big") + (5).to_bytes(4, "big")
    assert cdr_stamp_ns(big) == 3_000_000_005


def test_stamp_of_other_encapsulations_is_not_guessed():
    """PL_CDR_LE, CDR2_LE, D_CDR2_LE, PL_CDR2_LE: the stamp is not at byte 4 in all of
    them, so the CDR module does not read it there (issue 15); the recorder hands
    such a buffer to rclpy, and keeps one nobody reads at log time 0."""
    from delayed_arm_sim.interface import cdr

    body = (3).to_bytes(4, "little") + (5).to_bytes(4, "little")
    for kind in (0x03, 0x07, 0x09, 0x0B):
        assert cdr.stamp_ns(bytes([0, kind, 0, 0]) + body) is None
    assert cdr.stamp_ns(b"\x00\x01\x00\x00" + body) == 3_000_000_005
    assert cdr_stamp_ns(b"\x00\x03\x00\x00" + b"\xff" * 8, "sensor_msgs/msg/JointState") == 0


@pytest.mark.ros
def test_records_each_message_at_its_stamp(h, tmp_path):
    out = tmp_path / "rec"
    config = "plant:\n  ros__parameters:\n    gravity: 9.81\n"
    recorder = h.add(Recorder(output=str(out), topics=[JOINT_STATES, CLOCK],
                              config_text=config, context=h.context))
    states = h.publisher(JointState, JOINT_STATES)
    clocks = h.publisher(Clock, CLOCK)
    h.wait_matched(states)
    h.wait_matched(clocks)
    n = 120
    stamps = [5_000_000_000 + k * T_S for k in range(n)]
    for k, t in enumerate(stamps):
        states.publish(joint_state(t, k))
        if k % 10 == 0:
            msg = Clock()
            set_stamp(msg.clock, t)
            clocks.publish(msg)
        if k % 20 == 19:             # let the recorder keep up with the probe
            h.spin_until(lambda: recorder.counts()[JOINT_STATES] == k + 1, "recorder")
    h.spin_until(lambda: recorder.counts() == {JOINT_STATES: n, CLOCK: n // 10}, "all")
    recorder.close()

    typestore = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([out], default_typestore=typestore) as reader:
        got = {}
        for connection, log_time, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            got.setdefault(connection.topic, []).append((log_time, msg))
    assert [t for t, _ in got[JOINT_STATES]] == stamps
    assert [m.position[0] for _, m in got[JOINT_STATES]] == [float(k) for k in range(n)]
    assert [t for t, _ in got[CLOCK]] == stamps[::10]

    bag = open_bag(out)
    assert bag.metadata[CONFIG_METADATA] == {"path": "", "text": config}
    run = bag.metadata[RUN_METADATA]
    assert json.loads(run["counts"]) == {JOINT_STATES: n, CLOCK: n // 10}
    assert 0.0 < float(run["wall_time"]) < 60.0


@pytest.mark.ros
def test_closing_twice_and_counts_after_close(h, tmp_path):
    recorder = h.add(Recorder(output=str(tmp_path / "r"), topics=[DIAGNOSTICS],
                              context=h.context))
    recorder.close()
    recorder.close()
    assert recorder.counts() == {DIAGNOSTICS: 0}
    assert open_bag(tmp_path / "r").topics == {DIAGNOSTICS: ("sensor_msgs/msg/JointState", 0)}


@pytest.mark.ros
@pytest.mark.parametrize("kwargs, message", [
    ({}, "parameter 'output' (bag directory) is required"),
    ({"topics": ["/nope"]}, "parameter 'topics': /nope is not a loop topic"),
    ({"config_file": "/no/such/file.yaml"}, "parameter 'config_file': cannot read"),
])
def test_bad_parameters_are_one_line(h, tmp_path, kwargs, message):
    if kwargs:
        kwargs["output"] = str(tmp_path / "o")
    with pytest.raises(ParameterError) as err:
        Recorder(context=h.context, **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.ros
def test_output_in_the_way_is_a_parameter_error(h, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(ParameterError, match="parameter 'output': bag output .* exists"):
        Recorder(output=str(tmp_path / "full"), context=h.context)


def _recorder_process(out: Path, extra=()):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-m", "delayed_arm_sim.nodes.recorder_node", "--ros-args",
         "-p", f"output:={out}", *extra],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_idle(pid: int, timeout: float = 20.0, quiet: float = 0.3):
    """Wait until process ``pid`` is not running and has used no CPU for
    ``quiet`` s (its queue is drained), instead of a fixed sleep that a loaded
    machine can outlast; Linux /proc, else a plain sleep of ``quiet``."""
    stat = Path(f"/proc/{pid}/stat")
    if not stat.exists():
        time.sleep(quiet)
        return

    def sample():
        fields = stat.read_text().rsplit(")", 1)[1].split()
        return fields[0], int(fields[11]) + int(fields[12])    # state, utime + stime

    deadline = time.monotonic() + timeout
    last, since = sample(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.05)
        now = sample()
        if now[0] == "R" or now[1] != last[1]:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return
    raise AssertionError(f"process {pid} did not go idle within {timeout} s")


@pytest.mark.ros
@pytest.mark.processes
def test_sigterm_finishes_the_bag(h, tmp_path):
    out = tmp_path / "proc"
    config = tmp_path / "params.yaml"
    config.write_text("/**:\n  ros__parameters:\n    control_period: 0.0002\n")
    proc = _recorder_process(out, ["-p", f"config_file:={config}"])
    try:
        states = h.publisher(JointState, JOINT_STATES)
        h.wait_matched(states)
        n = 30
        for k in range(n):
            states.publish(joint_state(k * T_S, k))
        assert states.wait_for_all_acked(Duration(seconds=10))   # in the recorder's queue
        _wait_idle(proc.pid)                # and through its callbacks (microseconds each)
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, output
    assert "recording 5 topics" in output
    assert "Traceback" not in output
    assert (out / "metadata.yaml").is_file()
    bag = open_bag(out)                     # finished: no recovery needed
    assert not bag.truncated
    assert bag.topics[JOINT_STATES] == ("sensor_msgs/msg/JointState", n)
    assert [m.log_time_ns for m in bag.messages([JOINT_STATES])] == [k * T_S for k in range(n)]
    assert bag.metadata[CONFIG_METADATA]["text"] == config.read_text()
    assert json.loads(bag.metadata[RUN_METADATA]["counts"])[JOINT_STATES] == n


@pytest.mark.processes
def test_missing_output_exits_2_with_one_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run(
        [sys.executable, "-m", "delayed_arm_sim.nodes.recorder_node"],
        env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "recorder: bad parameter: parameter 'output' (bag directory) is required"]


@pytest.mark.ros
def test_the_recorder_reads_2e_4_in_its_config_file_as_rcl_does(h, tmp_path):
    """stop_after_steps waits for every recorded topic of the run in config_file:
    at T_s = 1e-3 and /clock at 1 kHz, 2 steps send 2 /clock messages (the
    defaults, T_s = 0.2 ms, would send 1)."""
    config = tmp_path / "run.yaml"
    config.write_text("/**:\n  ros__parameters:\n    control_period: 1e-3\n")
    topics = [JOINT_STATES, EFFORT_COMMAND, CLOCK]
    recorder = h.add(
        Recorder(
            output=str(tmp_path / "bag"),
            topics=topics,
            config_file=str(config),
            context=h.context,
            parameter_overrides=[Parameter("stop_after_steps", value=2)],
        )
    )
    publishers = {t: h.publisher(Clock if t == CLOCK else JointState, t) for t in topics}
    for pub in publishers.values():
        h.wait_matched(pub)

    def publish(topic, t_ns):
        msg = Clock() if topic == CLOCK else JointState()
        set_stamp(msg.clock if topic == CLOCK else msg.header.stamp, t_ns)
        publishers[topic].publish(msg)

    for k in range(2):
        publish(JOINT_STATES, k * 1_000_000)
        publish(EFFORT_COMMAND, k * 1_000_000)
    publish(CLOCK, 0)
    h.spin_until(
        lambda: recorder.counts()[CLOCK] == 1 and recorder.idle_for(4 * STOP_GRACE),
        "the first messages, then a quiet while",
    )
    h.executor.spin_once(timeout_sec=0.2)
    assert not recorder.done  # the second /clock is still to come
    publish(CLOCK, 1_000_000)
    h.spin_until(lambda: recorder.done, "the recorder to stop")
    assert recorder.counts() == {JOINT_STATES: 2, EFFORT_COMMAND: 2, CLOCK: 2}


def _end(name, counts, level=0, run_id=""):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    return DiagnosticStatus(level=level, name=name, hardware_id=run_id, message="finished",
                            values=[KeyValue(key=k, value=str(v)) for k, v in counts.items()])


@pytest.mark.ros
@pytest.mark.parametrize("sent, code", [(3, 0), (1, 1)], ids=["complete", "joined late"])
def test_the_recorder_ends_on_the_runs_end_once_it_holds_what_was_announced(
        h, tmp_path, capfd, sent, code):
    """The plant announces 3 /joint_states, the controller (answering later) 3
    commands; a recorder that got them all closes with '; complete', one that
    got 1 of each says 'missed 2 of 3 ...' and exits 1 (after END_GRACE)."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from delayed_arm_sim.interface.topics import RUN_END
    from delayed_arm_sim.ros.qos import run_end_qos

    topics = [JOINT_STATES, EFFORT_COMMAND]
    recorder = h.add(Recorder(output=str(tmp_path / "bag"), topics=topics, context=h.context))
    publishers = {t: h.publisher(JointState, t) for t in topics}
    ends = h.probe.create_publisher(DiagnosticStatus, RUN_END, run_end_qos())
    for pub in (*publishers.values(), ends):
        h.wait_matched(pub)
    for k in range(sent):
        for pub in publishers.values():
            pub.publish(joint_state(k * T_S, k))
    ends.publish(_end("plant", {JOINT_STATES: 3, "/clock": 1}))
    h.executor.spin_once(timeout_sec=0.3)
    assert not recorder.done                # /effort_command's count is still to come
    ends.publish(_end("controller", {EFFORT_COMMAND: 3}))
    h.spin_until(lambda: recorder.done, "the recorder to end", timeout=20)
    assert recorder.exit_code == code
    err = capfd.readouterr().err
    if code == 0:
        assert "recorded 6 messages to" in err and "; complete" in err
    else:
        assert "missed 2 of 3 /joint_states, 2 of 3 /effort_command" in err
    run = open_bag(tmp_path / "bag").metadata[RUN_METADATA]
    assert json.loads(run["announced"]) == {JOINT_STATES: 3, EFFORT_COMMAND: 3}
