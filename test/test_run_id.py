"""The loop's data path is closed to outsiders (issue 13): the run id in header.frame_id.

rclpy 7.1 gives a node no publisher GID per message, so every run carries an id
of its own (``/**.run_id``, fresh for every ``delayed-arm run``) in
``header.frame_id`` of every loop message.  A node given one takes only
messages that carry it and counts the rest under one reason; the recorder
refuses them too (and a /clock that is not the run's next tick) and stores the
counts; ``report`` skips what does not carry the bag's run id.  With ``run_id``
empty (a node started alone) everything is as before.  Expected values are
written out by hand: the reason string, the CDR bytes of a frame_id, the
counts of what each test sends.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from adaptive_nn_controller.controller_node import ControllerNode
from delayed_arm_sim.core.law_interface import Controller
from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA, BagWriter, open_bag
from delayed_arm_sim.core.params import ParameterError, experiment_configs, parameter_tree
from delayed_arm_sim.report.report import report
from delayed_arm_sim.nodes.delay_node import DelayNode
from delayed_arm_sim.nodes.plant_node import PlantNode
from delayed_arm_sim.nodes.recorder_node import Recorder

sys.path.insert(0, str(Path(__file__).parent))
import experiment_helpers as eh  # noqa: E402
import report_helpers as rh  # noqa: E402
from ros_node_helpers import core_config, overrides  # noqa: E402

T_S = eh.T_S_NS
RUN = "run-a"
OTHER = "run-b"                   # the same length: only the bytes tell them apart
REASON = "not this run's (header.frame_id)"


def _stamp(stamp, t_ns):
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def state(t_ns, frame="", position=(0.0, 0.0), velocity=(0.0, 0.0), effort=(0.0, 0.0)):
    m = JointState()
    _stamp(m.header.stamp, t_ns)
    m.header.frame_id = frame
    m.name = ["joint1", "joint2"]
    m.position, m.velocity, m.effort = list(position), list(velocity), list(effort)
    return m


def command(t_ns, effort, frame=""):
    return state(t_ns, frame, position=(), velocity=(), effort=effort)


def clock(t_ns):
    m = Clock()
    _stamp(m.clock, t_ns)
    return m


def reference(frame, samples):
    """points[j] at t_j = j T_s: (y_r, ẏ_r); ÿ_r = 0."""
    m = JointTrajectory()
    m.header.frame_id = frame
    m.joint_names = ["joint1", "joint2"]
    for j, (y, yd) in enumerate(samples):
        p = JointTrajectoryPoint()
        p.positions, p.velocities, p.accelerations = list(y), list(yd), [0.0, 0.0]
        _stamp(p.time_from_start, j * T_S)
        m.points.append(p)
    return m


def run_config(run_id=RUN, clock_rate=1000.0) -> str:
    return (f"/**:\n  ros__parameters:\n    run_id: {run_id}\n"
            f"plant:\n  ros__parameters:\n    clock_rate: {clock_rate}\n")


# ------------------------------------------------------------------ the parameter


def test_run_id_is_a_shared_parameter_checked_in_one_line():
    tree = parameter_tree({"/**": {"ros__parameters": {"run_id": RUN}}})
    assert {c.run_id for c in experiment_configs(tree)} == {RUN}
    assert {c.run_id for c in experiment_configs(parameter_tree())} == {""}
    for bad in ("a b", "x" * 65, "run/1", 7):
        with pytest.raises(ParameterError) as err:
            experiment_configs(parameter_tree({"/**": {"ros__parameters": {"run_id": bad}}}))
        assert str(err.value).startswith("plant.run_id: must be ") and "\n" not in str(err.value)
    split = parameter_tree({"/**": {"ros__parameters": {"run_id": RUN}},
                            "controller": {"ros__parameters": {"run_id": OTHER}}})
    with pytest.raises(ParameterError, match="^run_id: plant, reference and controller must "
                                             "share one value"):
        experiment_configs(split)


# ------------------------------------------------------------------ the loop nodes


class PlantProbe:
    """The probe as the controller of a plant with ``params``."""

    def __init__(self, h, params):
        self.h = h
        self.states = h.subscribe(JointState, "/joint_states")
        self.clocks = h.subscribe(Clock, "/clock")      # the plant's clock_readers
        self.cmd = h.publisher(JointState, "/effort_command")
        self.plant = h.make(PlantNode, params)
        h.spin_until(lambda: self.states, "sample 0")
        h.wait_matched(self.cmd)

    def refused(self, msg, n):
        self.cmd.publish(msg)
        self.h.spin_until(lambda: sum(self.plant.dropped.values()) >= n, f"{n} refusals")

    def taken(self, msg):
        n = len(self.states)
        self.cmd.publish(msg)
        self.h.spin_until(lambda: len(self.states) > n, f"sample {n}")
        return self.states[-1]


@pytest.mark.ros
def test_the_plant_refuses_a_command_of_no_or_another_run_and_steps_on_the_runs(h):
    loop = PlantProbe(h, {"run_id": RUN})
    assert loop.states[0].header.frame_id == RUN
    loop.refused(command(0, (9.0, 9.0)), 1)                 # a node without the run id
    loop.refused(command(0, (9.0, 9.0), OTHER), 2)          # another run's
    odd = command(0, (9.0, 9.0), OTHER)                     # another layout: read by field
    odd.position = [1.0, 2.0]
    loop.refused(odd, 3)
    assert loop.plant.sim.k == 0 and len(loop.states) == 1
    assert loop.plant.dropped == {REASON: 3}
    s1 = loop.taken(command(0, (1.0, 2.0), RUN))
    assert s1.header.frame_id == RUN and list(s1.effort) == [1.0, 2.0]
    other_layout = command(T_S, (3.0, 4.0), RUN)
    other_layout.velocity = [5.0, 6.0]                      # the generic reader takes it
    s2 = loop.taken(other_layout)
    assert list(s2.effort) == [3.0, 4.0]
    assert loop.plant.dropped == {REASON: 3}


@pytest.mark.ros
def test_a_plant_with_an_empty_run_id_takes_any_frame_id_and_sends_none(h):
    loop = PlantProbe(h, {"run_id": ""})
    assert loop.states[0].header.frame_id == ""
    s1 = loop.taken(command(0, (1.0, 2.0), OTHER))
    s2 = loop.taken(command(T_S, (3.0, 4.0), ""))
    assert [list(s.effort) for s in (s1, s2)] == [[1.0, 2.0], [3.0, 4.0]]
    assert {s.header.frame_id for s in loop.states} == {""}
    assert not loop.plant.dropped


@pytest.mark.ros
def test_the_controller_refuses_samples_and_references_of_another_run(h):
    params = {"run_id": RUN, "diagnostics_every": 1}
    efforts = h.subscribe(JointState, "/effort_command")
    diags = h.subscribe(JointState, "/controller/diagnostics")
    states = h.publisher(JointState, "/joint_states")
    refs = h.publisher(JointTrajectory, "/reference")
    ctrl = h.make(ControllerNode, params)
    h.wait_matched(states)
    h.wait_matched(refs)
    q, qdot, y, yd = (0.1, -0.2), (0.3, 0.05), (0.09, -0.195), (0.19, -0.095)

    def refused(pub, msg, n):
        pub.publish(msg)
        h.spin_until(lambda: sum(ctrl.dropped.values()) >= n, f"{n} refusals")

    refused(refs, reference(OTHER, [((5.0, 5.0), (0.0, 0.0))]), 1)
    refused(states, state(0, "", q, qdot), 2)
    refused(states, state(0, OTHER, q, qdot), 3)
    assert ctrl.reference == {} and not ctrl.pending and efforts == []
    states.publish(state(0, RUN, q, qdot))                  # waits for the run's reference
    h.spin_until(lambda: len(ctrl.pending) == 1, "the run's sample queued")
    refs.publish(reference(RUN, [(y, yd)]))
    h.spin_until(lambda: efforts and diags, "the answer to sample 0")
    u, diagnostics = Controller(core_config("controller", params)).step(
        0.0, q, qdot, y, yd)
    assert list(efforts[0].effort) == list(u)               # the run's reference, not (5, 5)
    assert efforts[0].header.frame_id == diags[0].header.frame_id == RUN
    assert list(diags[0].position) == list(diagnostics)
    assert ctrl.dropped == {REASON: 3}


@pytest.mark.ros
def test_a_relay_takes_only_the_runs_input_and_its_output_carries_the_run_id(h):
    relay = h.add(DelayNode("feedback_delay", context=h.context, parameter_overrides=overrides(
        {"run_id": RUN, "model": "constant", "delay": 0.0})))
    out = h.subscribe(JointState, "/feedback_delay/joint_states")
    pub = h.publisher(JointState, "/joint_states")
    h.wait_matched(pub)
    pub.publish(state(0, OTHER, (7.0, 7.0)))
    pub.publish(state(0, "", (8.0, 8.0)))
    pub.publish(state(0, RUN, (1.0, 2.0)))
    pub.publish(state(T_S, RUN, (3.0, 4.0)))
    h.spin_until(lambda: len(out) >= 2, "2 relayed samples")
    assert [list(m.position) for m in out] == [[1.0, 2.0], [3.0, 4.0]]
    assert {m.header.frame_id for m in out} == {RUN}
    assert relay.dropped == {REASON: 2}


# ------------------------------------------------------------------ the recorder


@pytest.mark.ros
def test_the_recorder_refuses_another_runs_messages_and_clocks_off_the_runs_ticks(h, tmp_path):
    """clock_rate 1000 Hz at T_s = 0.2 ms: the run's /clock is 0, 1, 2, 3 ms."""
    out = tmp_path / "rec"
    recorder = h.add(Recorder(output=str(out), topics=["/joint_states", "/clock"],
                              config_text=run_config(), context=h.context,
                              parameter_overrides=overrides({"run_id": RUN})))
    states = h.publisher(JointState, "/joint_states")
    clocks = h.publisher(Clock, "/clock")
    h.wait_matched(states)
    h.wait_matched(clocks)
    for t, frame in ((0, RUN), (T_S, OTHER), (T_S, ""), (T_S, RUN)):
        states.publish(state(t, frame))
    ms = 1_000_000
    for t in (0, ms, 3 * ms // 2, 2 * ms, 2 * ms, ms, 3 * ms):
        clocks.publish(clock(t))
    h.spin_until(lambda: recorder.refused() == {"/joint_states": 2, "/clock": 3}
                 and recorder.counts() == {"/joint_states": 2, "/clock": 4}, "every message")
    recorder.close()
    bag = open_bag(out)
    assert [m.log_time_ns for m in bag.messages(["/clock"])] == [0, ms, 2 * ms, 3 * ms]
    assert [m.log_time_ns for m in bag.messages(["/joint_states"])] == [0, T_S]
    run = bag.metadata[RUN_METADATA]
    assert json.loads(run["refused"]) == {"/clock": 3, "/joint_states": 2}
    assert json.loads(run["counts"]) == {"/joint_states": 2, "/clock": 4}


@pytest.mark.ros
def test_a_recorder_with_an_empty_run_id_records_everything_as_before(h, tmp_path):
    out = tmp_path / "rec"
    recorder = h.add(Recorder(output=str(out), topics=["/joint_states", "/clock"],
                              context=h.context, parameter_overrides=overrides({"run_id": ""})))
    states = h.publisher(JointState, "/joint_states")
    clocks = h.publisher(Clock, "/clock")
    h.wait_matched(states)
    h.wait_matched(clocks)
    for t, frame in ((0, RUN), (T_S, OTHER), (2 * T_S, "")):
        states.publish(state(t, frame))
    for t in (5, 0, 7):
        clocks.publish(clock(t))
    h.spin_until(lambda: recorder.counts() == {"/joint_states": 3, "/clock": 3}, "everything")
    recorder.close()
    assert recorder.refused() == {}
    assert "refused" not in open_bag(out).metadata[RUN_METADATA]


@pytest.mark.ros
@pytest.mark.parametrize("config, message", [
    (None, "parameter 'run_id': needs the run's config_file or config_text"),
    (run_config(OTHER), "parameter 'run_id': 'run-a' is not the run of config_text "
                        "(/**.run_id 'run-b')"),
    ("plant:\n  ros__parameters:\n    clock_rate: 0.5\n",
     "parameter 'config_text': plant.clock_rate: must be >= 1"),
])
def test_a_recorder_with_a_run_id_needs_the_runs_config_one_line(h, tmp_path, config, message):
    with pytest.raises(ParameterError) as err:
        Recorder(output=str(tmp_path / "o"), config_text=config, context=h.context,
                 parameter_overrides=overrides({"run_id": RUN}))
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


# ------------------------------------------------------------------ report


def _write_bag(path, messages, config=None, run=None):
    """A bag of (topic, type name, message, log time, header.frame_id), with the
    config and run records given."""
    writer = BagWriter(path)
    added = set()
    for topic, type_name, m, t, frame in messages:
        if topic not in added:
            writer.add_topic(topic, type_name)
            added.add(topic)
        if hasattr(m, "header"):
            m.header.frame_id = frame
        writer.write(topic, bytes(serialize_message(m)), t)
    if config is not None:
        writer.add_metadata(CONFIG_METADATA, {"path": "", "text": config})
    writer.add_metadata(RUN_METADATA, {"wall_time": repr(rh.WALL_TIME), **(run or {})})
    writer.close()
    return path


def test_report_skips_and_counts_what_does_not_carry_the_bags_run_id(tmp_path):
    """report_helpers' hand-made run with run id run-a, and messages of other runs
    that would change every number: commands of 5000 N m at the run's stamps
    (written first, so that the first-of-each-stamp rule alone would keep them),
    three samples without a run id after the run's end, a reference of another
    run with y_r = (7, 7) first, and diagnostics with W1_norm 42 last."""
    js, traj = "sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory"
    t = rh.T_S_NS
    messages = [("/reference", traj, rh.trajectory(0, [(0, (7.0, 7.0))]), 0, OTHER)]
    messages += [("/effort_command", js, rh.joint_state(k * t, effort=(5000.0, 5000.0)),
                  k * t, OTHER) for k in range(rh.STEPS)]
    messages += [(*m, RUN) for m in rh.run_messages()]
    messages += [("/joint_states", js, rh.joint_state(k * t, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)),
                  k * t, "") for k in range(rh.STEPS, rh.STEPS + 3)]
    messages.append(("/controller/diagnostics", js,
                     rh.joint_state(5 * t, (42.0, 42.0, 1.0), names=rh.LABELS), 5 * t, OTHER))
    config = f"/**:\n  ros__parameters:\n    control_period: 0.5\n    run_id: {RUN}\n"
    metrics = report(_write_bag(tmp_path / "bag", messages, config), tmp_path / "out")
    for key, value in rh.EXPECTED.items():
        assert metrics[key] == pytest.approx(value, rel=1e-12), key
    assert metrics["joint_state_samples"] == rh.STEPS
    assert metrics["foreign_messages"] == {"/controller/diagnostics": 1, "/effort_command": 6,
                                           "/joint_states": 3, "/reference": 1}
    assert "refused_messages" not in metrics


def test_report_shows_what_the_recorder_refused(tmp_path):
    """The run record of a recorder with a run id: the non-zero counts reach metrics.json."""
    messages = [(*m, RUN) for m in rh.run_messages()]
    config = f"/**:\n  ros__parameters:\n    control_period: 0.5\n    run_id: {RUN}\n"
    run = {"refused": json.dumps({"/clock": 0, "/effort_command": 300})}
    metrics = report(_write_bag(tmp_path / "bag", messages, config, run), tmp_path / "out")
    assert metrics["refused_messages"] == {"/effort_command": 300}
    assert metrics["steps"] == rh.STEPS and "foreign_messages" not in metrics


# ------------------------------------------------------------------ delayed-arm run


@pytest.mark.processes
def test_every_run_has_a_fresh_id_in_its_params_and_every_message(tmp_path):
    """An earlier run's own params.yaml (holding its id) runs again, silently, with
    a new id; the bag's messages carry the id its params.yaml names."""
    first = eh.run_cli("run", "--headless", "--duration", "0.01", "--out", tmp_path / "a",
                       "--no-progress")
    assert first.returncode == 0, first.stderr
    again = eh.run_cli("run", "--headless", "--duration", "0.01", "--config",
                       tmp_path / "a" / "params.yaml", "--out", tmp_path / "b", "--no-progress")
    assert again.returncode == 0 and "note:" not in again.stderr, again.stderr
    ids = [eh.run_id_of(tmp_path / d) for d in "ab"]
    assert ids[0] != ids[1]
    assert all(re.fullmatch(r"run-[0-9a-f]{16}", i) for i in ids), ids
    for d in "ab":
        topics = ["/joint_states", "/effort_command", "/reference", "/controller/diagnostics"]
        found = eh.loop_messages(tmp_path / d, topics)       # checks every message's id
        # 50 steps; /reference chunks of 100 points (20 ms) up to the last /clock,
        # 9 ms, + lookahead 50 ms: ceil(59 / 20) = 3; diagnostics every 5th: 10
        assert [len(found[t]) for t in topics] == [50, 50, 3, 10]
        assert "foreign_messages" not in json.loads((tmp_path / d / "metrics.json").read_text())


@pytest.mark.ros
@pytest.mark.processes
def test_a_foreign_node_answering_the_plant_is_refused_and_changes_nothing(tmp_path):
    """Another node on the run's domain answers 300 /joint_states samples with a
    valid command at the awaited stamp, without the run id (issue 13, item 6:
    such commands used to be taken; then the run failed naming the surplus).
    Now the plant and the recorder refuse them at arrival: the run exits 0 with
    a lone run's steps and metrics, the bag holds only the run's commands, and
    metrics.json counts the 300 refused."""
    import rclpy

    from delayed_arm_sim.interface.cdr import JointStateEncoder, JointStateReader
    from delayed_arm_sim.ros.executor import make_executor, spin_until
    from delayed_arm_sim.interface.topics import JOINT_NAMES
    from delayed_arm_sim.ros.qos import loop_qos

    duration = 2
    # the plant's first sample waits for a third /clock reader (after the reference
    # and the recorder): the intruder's, subscribed once its commands reach the
    # plant and the recorder
    config = tmp_path / "c.yaml"
    config.write_text("plant:\n  ros__parameters:\n    clock_readers: 3\n")
    lone = eh.run_cli("run", "--headless", "--duration", duration, "--config", config,
                      "--out", tmp_path / "lone", "--no-progress")
    assert lone.returncode == 0, lone.stderr
    out = tmp_path / "o"
    proc = eh.start_cli("run", "--processes", "--duration", duration, "--config", config,
                        "--out", out, "--no-progress")
    children, context, executor, node = [], None, None, None
    sent = []
    try:
        def nodes_started():
            children[:] = [c for c in eh.descendants(proc.pid) if eh.node_executable(c)]
            return children
        eh.wait_for(nodes_started, "node processes of the run", proc)
        domain = eh.domain_of(children[0].pid)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        node = rclpy.create_node("intruder", context=context)
        executor = make_executor([node], context=context)
        reader = JointStateReader(JOINT_NAMES)
        answer = JointStateEncoder(JOINT_NAMES, position=False, velocity=False)
        pub = node.create_publisher(JointState, "/effort_command", loop_qos())

        def on_state(data):               # 300 answers, each at the awaited stamp
            if len(sent) >= 300:
                return
            stamp = reader.read(data)[0]
            pub.publish(answer.encode(stamp, effort=(0.0, 0.0)))
            sent.append(stamp)

        node.create_subscription(JointState, "/joint_states", on_state, loop_qos(), raw=True)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= 2, timeout_sec=60)
        node.create_subscription(Clock, "/clock", lambda msg: None, loop_qos())
        assert spin_until(executor, lambda: proc.poll() is not None, timeout_sec=120)
        _, stderr = proc.communicate(timeout=10)
    finally:
        eh.kill_all(proc, children)
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        if context is not None:
            context.try_shutdown()
    assert len(sent) == 300, f"the intruder answered only {len(sent)} samples"
    assert proc.returncode == 0, stderr
    steps = eh.steps_of(duration)                             # 10 000
    metrics = json.loads((out / "metrics.json").read_text())
    expected = json.loads((tmp_path / "lone" / "metrics.json").read_text())
    assert metrics.pop("refused_messages") == {"/effort_command": 300}
    timing = ("wall_time", "real_time_factor")
    assert {k: v for k, v in metrics.items() if k not in timing} == \
        {k: v for k, v in expected.items() if k not in timing}
    assert metrics["steps"] == steps and "foreign_messages" not in metrics
    commands = eh.read_with_rosbags(out)["/effort_command"][1]
    assert [t for t, _ in commands] == [k * T_S for k in range(steps)]
    assert {m.header.frame_id for _, m in commands} == {eh.run_id_of(out)}
    assert all(math.isfinite(v) for _, m in commands for v in m.effort)
