"""The live view over the Foxglove WebSocket protocol, with a real client.

``delayed-arm run --foxglove`` / ``play --foxglove`` as subprocesses (the
installed command), each on a port of its own (``--foxglove-port 0``: the
server picks a free one and prints it); the client is ``foxglove_client``
(the ``websockets`` package, protobuf decoded from the advertised schema),
the bag is read back with rosbags.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import signal
import socket
import threading
import time
import xml.etree.ElementTree as ET

import pytest

from delayed_arm_sim.core.kinematics import forward_kinematics
from experiment_helpers import (EXPECTED_TYPES, REPO, kill_all, one_line, read_with_rosbags,
                                run_cli, start_cli)
from foxglove_client import FoxgloveClient, protobuf_class

pytestmark = pytest.mark.processes

L_A, L_B = 0.36, 0.32                      # the paper's link lengths (config/paper.yaml)
VIEWER = ("/viewer/tf", "/viewer/scene", "/viewer/series")
URL = re.compile(r"foxglove: serving on ws://127\.0\.0\.1:(\d+)")
DONE = "foxglove: done; still serving on ws://127.0.0.1:"


class Lines:
    """A child's stderr read by a thread; ``port()`` waits for the URL line."""

    def __init__(self, proc):
        self.lines, self.proc = [], proc
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)

    def port(self, timeout=60.0) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.lines:
                match = URL.search(line)
                if match:
                    return int(match.group(1))
            if self.proc.poll() is not None and not self._thread.is_alive():
                break
            time.sleep(0.02)
        raise AssertionError(f"no URL line: {''.join(self.lines)}")

    def saw(self, text: str) -> bool:
        return any(text in line for line in self.lines)

    def end_run(self, timeout=120.0) -> int:
        """After the run the server stays open: wait for its line, then Ctrl-C;
        the exit status."""
        deadline = time.monotonic() + timeout
        while not self.saw(DONE) and self.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert self.saw(DONE) and self.proc.poll() is None, "".join(self.lines)
        self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=30)


def quat_rotate(q, v):
    """v rotated by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 q_vec × v;  v' = v + w t + q_vec × t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def positions_in(frames: dict, root: str) -> dict:
    """Origin of every frame in ``root`` from {child: (parent, translation, rotation)}."""
    out = {root: ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    pending = dict(frames)
    while pending:
        progressed = False
        for child, (parent, t, r) in list(pending.items()):
            if parent in out:
                p, q = out[parent]
                d = quat_rotate(q, t)
                out[child] = ((p[0] + d[0], p[1] + d[1], p[2] + d[2]), quat_mul(q, r))
                del pending[child]
                progressed = True
        if not progressed:
            break
    return {name: p for name, (p, _) in out.items()}


def decode_tf(cls, payload) -> tuple[int, dict]:
    msg = cls.FromString(payload)
    frames, stamps = {}, set()
    for t in msg.transforms:
        stamps.add(t.timestamp.seconds * 10**9 + t.timestamp.nanos)
        frames[t.child_frame_id] = (
            t.parent_frame_id, (t.translation.x, t.translation.y, t.translation.z),
            (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
    assert len(stamps) == 1
    return stamps.pop(), frames


def assert_frames_are_fk(frames: dict, q):
    assert set(frames) == {"base", "link1", "link2", "end_point"}
    pos = positions_in(frames, "base")
    x1, y1, x2, y2 = forward_kinematics(q[0], q[1], L_A, L_B)
    assert pos["link1"] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert pos["link2"] == pytest.approx((x1, y1, 0.0), abs=1e-9)
    assert pos["end_point"] == pytest.approx((x2, y2, 0.0), abs=1e-9)
    # and the base stands upright in the world: its y (against gravity) is the world's z
    world = positions_in(frames, "world")
    assert world["end_point"] == pytest.approx((x2, 0.0, y2), abs=1e-9)


def by_stamp(messages):
    out = {}
    for _, msg in messages:
        out[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = msg
    return out


def watch(port, subscribe, until, timeout=60.0):
    async def session():
        deadline = time.monotonic() + timeout
        client = await FoxgloveClient.connect(port, deadline)
        try:
            await client.receive_until(
                lambda c: c.server_info is not None and all(t in c.channels for t in subscribe),
                deadline)
            await client.subscribe(subscribe)
            await client.receive_until(until, deadline)
        finally:
            await client.close()
        return client
    return asyncio.run(session())


def test_run_served_live_matches_the_bag_and_the_metrics(tmp_path):
    """A client during `run --foxglove`: the advertised channels, a JointState's CDR
    as the bag holds it, frames at the forward kinematics of the recorded q; and
    the same metrics as a run without a viewer."""
    out = tmp_path / "live"
    proc = start_cli("run", "--duration", "3", "--out", out, "--no-progress", "--foxglove",
                     "--foxglove-port", "0")
    try:
        lines = Lines(proc)
        client = watch(lines.port(), ["/joint_states", "/viewer/tf", "/viewer/series"],
                       lambda c: len(c.received("/viewer/tf")) >= 5
                       and len(c.received("/viewer/series")) >= 5
                       and len(c.received("/joint_states")) >= 50)
        assert lines.end_run() == 0, "".join(lines.lines)
    finally:
        kill_all(proc)
    # the comparisons below run over what the client received: some of each
    assert len(client.received("/joint_states")) >= 50
    assert len(client.received("/viewer/tf")) >= 5
    assert len(client.received("/viewer/series")) >= 5
    assert client.server_info["op"] == "serverInfo"
    for topic, type_name in EXPECTED_TYPES.items():
        channel = client.channels[topic]
        assert (channel["schemaName"], channel["schemaEncoding"], channel["encoding"]) == (
            type_name, "ros2msg", "cdr")
        assert "MSG: " in channel["schema"] or topic == "/clock"
    assert client.channels["/viewer/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert client.channels["/viewer/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert client.channels["/viewer/series"]["encoding"] == "json"

    bag = read_with_rosbags(out)
    recorded = by_stamp(bag["/joint_states"][1])
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    live = client.received("/joint_states")
    for log_time, payload in live:
        msg = typestore.deserialize_cdr(payload, "sensor_msgs/msg/JointState")
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert stamp == log_time
        assert list(msg.position) == list(recorded[stamp].position)
        assert list(msg.velocity) == list(recorded[stamp].velocity)
        assert list(msg.effort) == list(recorded[stamp].effort)
    tf_class = protobuf_class(client.channels["/viewer/tf"])
    for log_time, payload in client.received("/viewer/tf"):
        stamp, frames = decode_tf(tf_class, payload)
        assert stamp == log_time
        assert_frames_are_fk(frames, recorded[stamp].position)
    for log_time, payload in client.received("/viewer/series"):
        values = json.loads(payload)
        assert values["q1"] == recorded[log_time].position[0]
        # the paper's reference, y_r1 = 1.5 sin t, and the error against it
        assert values["y_r1"] == pytest.approx(1.5 * math.sin(log_time / 1e9), abs=1e-12)
        assert values["e1"] == pytest.approx(values["q1"] - values["y_r1"], abs=1e-15)

    plain = tmp_path / "plain"
    done = run_cli("run", "--duration", "3", "--out", plain, "--no-progress")
    assert done.returncode == 0, done.stderr
    watched, unwatched = (json.loads((d / "metrics.json").read_text()) for d in (out, plain))
    for key in ("steps", "rms_tracking_error", "max_tracking_error", "max_abs_effort"):
        assert watched[key] == unwatched[key], key


def test_run_waits_for_a_client_is_paced_and_stays_open(tmp_path):
    """--wait-for-subscribers 1: the client gets every /joint_states from t = 0;
    --rate 0.5: the run takes at least twice its simulated time; after the end
    the server still serves a new client until Ctrl-C, and the exit status is
    the run's."""
    out = tmp_path / "paced"
    proc = start_cli("run", "--duration", "0.4", "--out", out, "--no-progress", "--foxglove",
                     "--foxglove-port", "0", "--wait-for-subscribers", "1", "--rate", "0.5")
    try:
        lines = Lines(proc)
        port = lines.port()
        client = watch(port, ["/joint_states"], lambda c: lines.saw(DONE), timeout=120)
        late = watch(port, [], lambda c: "/joint_states" in c.channels)
        assert lines.end_run() == 0, "".join(lines.lines)
    finally:
        kill_all(proc)
    assert lines.saw("foxglove: waiting for 1 client to subscribe")
    assert [t for t, _ in client.received("/joint_states")] == [k * 200_000 for k in range(2000)]
    assert late.server_info is not None
    metrics = json.loads((out / "metrics.json").read_text())
    assert 0.05 < metrics["real_time_factor"] <= 0.5 * 1.001


@pytest.mark.parametrize("flag", [["--rate", "1"], ["--wait-for-subscribers", "1"]])
def test_pace_and_wait_only_with_foxglove(tmp_path, flag):
    done = run_cli("run", "--duration", "0.01", "--out", tmp_path / "never", *flag)
    assert done.returncode == 2
    assert one_line(done.stderr).endswith(f"{flag[0]}: only with --foxglove")


def make_bag(tmp_path, *extra):
    out = tmp_path / "bag"
    done = run_cli("run", "--headless", "--duration", "1", "--out", out, "--no-progress",
                   "--no-report", *extra)
    assert done.returncode == 0, done.stderr
    return out


def test_play_serves_the_bag_in_stamp_order_at_the_rate(tmp_path):
    bag = make_bag(tmp_path)
    recorded = by_stamp(read_with_rosbags(bag)["/joint_states"][1])
    rate = 0.5                                 # 1 s of simulated time: 2 s of wall time
    started = time.monotonic()
    proc = start_cli("play", bag, "--foxglove", "--foxglove-port", "0", "--rate", rate,
                     "--wait-for-subscribers", "1")
    try:
        lines = Lines(proc)
        client = watch(lines.port(), ["/joint_states", "/viewer/tf"],
                       lambda c: lines.saw(DONE), timeout=60)
        wall = time.monotonic() - started
        assert lines.end_run() == 0, "".join(lines.lines)
    finally:
        kill_all(proc)
    stamps = [t for t, _ in client.received("/joint_states")]
    assert stamps == sorted(recorded)           # --wait-for-subscribers: all, from the first
    assert set(stamps) <= set(recorded)
    # loosely timed: the received span of simulated time took about span / rate of wall time
    span_s = (stamps[-1] - stamps[0]) / 1e9
    assert wall >= 0.8 * span_s / rate
    assert wall < 10 * 1.0 / rate + 20
    tf_class = protobuf_class(client.channels["/viewer/tf"])
    for _, payload in client.received("/viewer/tf"):
        stamp, frames = decode_tf(tf_class, payload)
        assert_frames_are_fk(frames, recorded[stamp].position)


@pytest.mark.parametrize("command", ["run", "play"])
def test_port_in_use_gives_one_line_naming_it(tmp_path, command):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        if command == "run":
            out = tmp_path / "never"
            done = run_cli("run", "--duration", "0.01", "--out", out, "--foxglove",
                           "--foxglove-port", port)
            assert not out.exists()
        else:
            done = run_cli("play", make_bag(tmp_path), "--foxglove", "--foxglove-port", port)
    assert done.returncode == 2
    line = one_line(done.stderr, f"delayed-arm {command}: ")
    assert str(port) in line and "in use" in line


def test_viewer_topics_in_the_bag(tmp_path):
    """`run --viewer-topics`: viewer.mcap beside the bag holds the viewing topics every
    20 ms of simulated time, the frames at the forward kinematics of q; the bag reads
    as before."""
    from mcap.reader import make_reader
    bag = make_bag(tmp_path, "--viewer-topics")
    recorded = by_stamp(read_with_rosbags(bag)["/joint_states"][1])   # rosbags still reads it
    assert len(recorded) == 5000
    mcap_file = bag / "viewer" / "viewer.mcap"
    assert len(list(bag.glob("*.mcap"))) == 1          # the bag keeps rosbag2's layout
    tf, series = [], []
    with open(mcap_file, "rb") as handle:
        for schema, channel, message in make_reader(handle).iter_messages(
                topics=["/viewer/tf", "/viewer/series"]):
            if channel.topic == "/viewer/tf":
                fake = {"schemaName": schema.name, "schemaEncoding": "protobuf",
                        "schema": __import__("base64").b64encode(schema.data).decode()}
                tf.append((message.log_time, decode_tf(protobuf_class(fake), message.data)))
            else:
                series.append((message.log_time, json.loads(message.data)))
    assert [t for t, _ in tf] == [k * 20_000_000 for k in range(50)]
    for log_time, (stamp, frames) in tf:
        assert stamp == log_time
        assert_frames_are_fk(frames, recorded[stamp].position)
    # ϑ(t) of docs/MODEL.md (the paper's: 1.5 sin 0.8t, 0.7 cos 1.2t, clamped to [0, 1.5])
    for log_time, values in series:
        t = log_time / 1e9
        assert values["theta1"] == pytest.approx(min(max(1.5 * math.sin(0.8 * t), 0), 1.5))
        assert values["theta2"] == pytest.approx(min(max(0.7 * math.cos(1.2 * t), 0), 1.5))
        assert values["p1"] == pytest.approx(0.5 * math.sin(t) + 1.5)
    report = run_cli("report", bag)
    assert report.returncode == 0, report.stderr


def test_urdf_from_the_parameters(tmp_path):
    config = tmp_path / "long.yaml"
    config.write_text("plant:\n  ros__parameters:\n    link_length: [0.5, 0.25]\n")
    out = tmp_path / "arm.urdf"
    done = run_cli("urdf", "--config", config, "--out", out)
    assert done.returncode == 0, done.stderr
    robot = ET.parse(out).getroot()
    joints = {j.get("name"): j for j in robot.iter("joint")}
    assert joints["joint1"].get("type") == joints["joint2"].get("type") == "continuous"
    assert joints["joint2"].find("origin").get("xyz") == "0.5 0 0"
    assert joints["end_point_joint"].find("origin").get("xyz") == "0.25 0 0"
    assert {l.get("name") for l in robot.iter("link")} == {"base", "link1", "link2",
                                                             "end_point"}
    # the committed file is what the command makes of the paper's parameters
    paper = run_cli("urdf")
    assert paper.returncode == 0
    assert paper.stdout == (REPO / "urdf" / "two_link_arm.urdf").read_text()
    installed = REPO / ".venv" / "share" / "delayed_arm_sim" / "urdf" / "two_link_arm.urdf"
    assert installed.read_text() == paper.stdout


def test_layout_uses_only_served_topics():
    from delayed_arm_sim.viewer.scene import SERIES_FIELDS
    layout = json.loads((REPO / "docs" / "foxglove" / "layout.json").read_text())
    paths = [p["value"] for panel in layout["configById"].values()
             for p in panel.get("paths", [])]
    for path in paths:
        topic, field = path.rsplit(".", 1)
        assert topic == "/viewer/series" and field in SERIES_FIELDS, path
    wanted = {"q1", "y_r1", "q2", "y_r2", "u1", "u2", "e_norm", "theta1", "W1_norm"}
    assert wanted <= {p.rsplit(".", 1)[1] for p in paths}
    three_d = [c for k, c in layout["configById"].items() if k.startswith("3D!")]
    assert three_d and set(three_d[0]["topics"]) == {"/viewer/scene", "/viewer/tf"}


@pytest.mark.parametrize("mode", ["--processes", "--headless"])
def test_other_modes_served_and_recorded_whole(tmp_path, mode):
    """--processes: the viewer's node is one more subscriber, and the recorder still
    gets every step; --headless: its bag served afterwards, frames at the FK of q."""
    out = tmp_path / "run"
    proc = start_cli("run", mode, "--duration", "1", "--out", out, "--no-progress",
                     "--no-report", "--foxglove", "--foxglove-port", "0")
    try:
        lines = Lines(proc)
        client = watch(lines.port(), ["/viewer/tf"], lambda c: lines.saw(DONE))
        assert lines.end_run() == 0, "".join(lines.lines)
    finally:
        kill_all(proc)
    # --processes is not paced, and says so in one line
    assert lines.saw("--processes runs are not paced") == (mode == "--processes")
    recorded = by_stamp(read_with_rosbags(out)["/joint_states"][1])
    assert len(recorded) == 5000
    tf_class = protobuf_class(client.channels["/viewer/tf"])
    frames = client.received("/viewer/tf")
    assert frames
    for _, payload in frames:
        stamp, tf = decode_tf(tf_class, payload)
        assert_frames_are_fk(tf, recorded[stamp].position)


def test_play_loop_starts_over_in_a_new_session(tmp_path):
    """--loop: at the end the clients are told to clear (a new serverInfo, new
    sessionId) and the stamps start again from the bag's first."""
    from delayed_arm_sim.viewer.bags import serve_bag
    bag = tmp_path / "short"
    done = run_cli("run", "--headless", "--duration", "0.2", "--out", bag, "--no-progress",
                   "--no-report")
    assert done.returncode == 0, done.stderr
    started, stop = {}, threading.Event()
    server = threading.Thread(target=serve_bag, kwargs=dict(
        path=bag, rate=1.0, loop=True, port=0, stop=stop.is_set, announce=False,
        on_start=lambda view: started.setdefault("port", view.port)))
    server.start()
    sessions = []
    try:
        deadline = time.monotonic() + 30
        while "port" not in started and time.monotonic() < deadline:
            time.sleep(0.01)

        def restarted(c):
            if c.server_info and (not sessions or sessions[-1] != c.server_info["sessionId"]):
                sessions.append(c.server_info["sessionId"])
            stamps = [t for t, _ in c.received("/joint_states")]
            return len(sessions) >= 3 and any(b < a for a, b in zip(stamps, stamps[1:]))

        client = watch(started["port"], ["/joint_states"], restarted, timeout=30)
    finally:
        stop.set()
        server.join(timeout=10)
    stamps = [t for t, _ in client.received("/joint_states")]
    drops = [i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1]]
    assert drops and all(stamps[i] == 0 for i in drops)      # back to the bag's first stamp
    assert len(set(sessions)) >= 3
