"""``write_headless_bag`` writes, from arrays, the very messages the
message-by-message headless loop wrote before issue 9 (rebuilt here as
``_one_by_one`` from the single-message encoders and the reference node's
``PreviewSchedule``); the bag reads back through the mcap library and rosbags.
(Checked also against that loop itself, ``run/headless.py`` before
issue 9: the same messages in the same order.)"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
from delayed_arm_sim.bag import open_bag
from delayed_arm_sim.bag.headless_bag import reference_chunks, write_headless_bag
from delayed_arm_sim.core.params import experiment_configs, parameter_tree
from reference_gen.reference import PreviewSchedule


def _tree(duration, **reference):
    tree = parameter_tree()
    tree["plant"]["duration"] = duration
    tree["reference"].update(reference)
    return tree


@dataclasses.dataclass(frozen=True)
class Result:
    """The arrays of a SimulationResult, as read back from a bag."""

    t_ns: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    effort_held: np.ndarray
    u: np.ndarray
    y_r: np.ndarray
    y_r_dot: np.ndarray
    y_r_ddot: np.ndarray
    diagnostics_t_ns: np.ndarray
    diagnostics: np.ndarray
    steps: int
    error: str | None = None
    diverged_at: int | None = None
    control_period_ns: int = 200_000
    diagnostic_labels: tuple = DIAGNOSTIC_LABELS


def _messages(path):
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        channels = reader.get_summary().channels
        return [(channels[m.channel_id].topic, m.log_time, m.publish_time, bytes(m.data))
                for _, _, m in reader.iter_messages(log_time_order=False)], reader


def _one_by_one(out, result, plant_cfg, ref_cfg, ctl_cfg):
    """The message-by-message writing of the headless loop before issue 9 (the
    single-message encoders and the node's PreviewSchedule), from the same arrays."""
    from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
    from delayed_arm_sim.bag import BagWriter
    from delayed_arm_sim.interface import cdr
    from delayed_arm_sim.interface.topics import LOOP_QOS, LOOP_TOPICS
    from reference_gen.reference import ReferenceTrajectory

    period, preview = plant_cfg.control_period_ns, ref_cfg.preview_points
    reference = ReferenceTrajectory(ref_cfg)
    n = len(result.t_ns)

    def sample(k):
        if k < n:
            return (tuple(result.y_r[k]), tuple(result.y_r_dot[k]), tuple(result.y_r_ddot[k]))
        return reference.at_step(k)

    state = cdr.JointStateEncoder(("joint1", "joint2"))
    effort = cdr.JointStateEncoder(("joint1", "joint2"), position=False, velocity=False)
    diag = cdr.JointStateEncoder(DIAGNOSTIC_LABELS, velocity=False, effort=False)
    chunk = cdr.JointTrajectoryEncoder(("joint1", "joint2"), [j * period for j in range(preview)])
    schedule = PreviewSchedule(period, preview, ref_cfg.lookahead_ns)
    diagnostics = dict(zip(result.diagnostics_t_ns.tolist(), result.diagnostics.tolist()))
    with BagWriter(out) as writer:
        for topic, type_name in LOOP_TOPICS.items():
            writer.add_topic(topic, type_name, qos=LOOP_QOS)

        def publish(clock_ns):
            for first in schedule.due(clock_ns):
                samples = [sample(first + j) for j in range(preview)]
                writer.write("/reference", chunk.encode(first * period, samples), first * period)

        publish(0)
        for k, t in enumerate(result.t_ns.tolist()):
            if k % plant_cfg.clock_every == 0:
                writer.write("/clock", cdr.ClockEncoder().encode(t), t)
                publish(t)
            writer.write("/joint_states", state.encode(t, result.q[k], result.qdot[k],
                                                       result.effort_held[k]), t)
            writer.write("/effort_command", effort.encode(t, effort=result.u[k]), t)
            if t in diagnostics:
                writer.write("/controller/diagnostics", diag.encode(t, diagnostics[t]), t)


def _random_result(n, seed=1, diverged=False):
    rng = np.random.default_rng(seed)
    pairs = [rng.normal(size=(n, 2)) for _ in range(7)]
    if n:
        pairs[0][n // 2] = [np.nan, np.inf]
    diag_t = np.arange(0, n, 5, dtype=np.int64) * 200_000
    return Result(np.arange(n, dtype=np.int64) * 200_000, *pairs, diag_t,
                  rng.normal(size=(len(diag_t), 17)), n)


@pytest.mark.parametrize("n, reference", [
    (1500, {}), (1001, {"lookahead": 0.0123, "preview_points": 7}),
    (3, {"lookahead": 0.002, "preview_points": 1}), (0, {})])
def test_same_messages_as_one_message_at_a_time(tmp_path, n, reference):
    tree = _tree(n * 2e-4 or 1.0, **reference)
    configs = experiment_configs(tree)
    result = _random_result(n)
    write_headless_bag(tmp_path / "new", result, *configs, "", 0.0)
    _one_by_one(tmp_path / "old", result, *configs)
    (old_file,) = (tmp_path / "old").glob("*.mcap")
    (new_file,) = (tmp_path / "new").glob("*.mcap")
    new, _ = _messages(new_file)
    assert new == _messages(old_file)[0]
    assert len(new) >= 2 * n


def test_metadata_statistics_and_independent_readers(tmp_path):
    tree = _tree(0.3, lookahead=0.0123, preview_points=7)
    configs = experiment_configs(tree)
    result = _random_result(1500, seed=4)
    write_headless_bag(tmp_path / "new", result, *configs, "plant: {}\n", 1.5,
                       chunk_size=64 * 1024)                  # several chunks
    _one_by_one(tmp_path / "old", result, *configs)
    (new_file,) = (tmp_path / "new").glob("*.mcap")
    old, _ = _messages(next((tmp_path / "old").glob("*.mcap")))
    with open(new_file, "rb") as stream:
        reader = make_reader(stream)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        summary = reader.get_summary()
        in_time_order = [(summary.channels[m.channel_id].topic, m.log_time, bytes(m.data))
                         for _, _, m in reader.iter_messages(log_time_order=True)]
    assert metadata["delayed_arm_sim/config"] == {"path": "", "text": "plant: {}\n"}
    run = metadata["delayed_arm_sim/run"]          # the loop's 1.5 s, plus the writing
    assert run["mode"] == "headless" and 1.5 < float(run["wall_time"]) < 60
    counts = {}
    for topic, *_ in old:
        counts[topic] = counts.get(topic, 0) + 1
    assert summary.statistics.message_count == len(old)
    assert {summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()} == counts
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
    # the message indexes point at the messages: the library reads by them in time order
    assert sorted(in_time_order, key=lambda m: m[1]) == in_time_order
    assert len(in_time_order) == len(old)
    with AnyReader([tmp_path / "new"]) as rosbags_reader:
        assert {c.topic: c.msgcount for c in rosbags_reader.connections} == counts
        decoded = [rosbags_reader.deserialize(raw, c.msgtype)
                   for c, _, raw in rosbags_reader.messages()]
    assert len(decoded) == len(old)
    # and our reader merges by log time as the library does
    ours = [(m.topic, m.log_time_ns, m.data) for m in open_bag(tmp_path / "new").messages()]
    assert [m[1] for m in ours] == [m[1] for m in in_time_order]
    assert sorted(ours) == sorted(in_time_order)


@pytest.mark.parametrize("n, clock_every, points, lookahead", [
    (1000, 5, 100, 50 * 200_000), (37, 5, 7, 3 * 200_000 + 1), (0, 5, 10, 10**6),
    (11, 1, 1, 200_001), (250, 10, 3, 75 * 200_000)])
def test_reference_chunks_follow_the_preview_schedule(n, clock_every, points, lookahead):
    schedule = PreviewSchedule(200_000, points, lookahead)
    expected = [(first, -1) for first in schedule.due(0)]
    for k in range(0, n, clock_every):
        expected += [(first, k) for first in schedule.due(k * 200_000)]
    firsts, keys = reference_chunks(n, 200_000, clock_every, points, lookahead)
    assert firsts.tolist() == [f for f, _ in expected]
    assert keys.tolist() == [0 if k < 0 else k * 8 + 2 for _, k in expected]



def test_a_headless_run_checks_and_reports_its_bag_from_the_arrays(tmp_path, monkeypatch):
    """run --headless reads its bag back neither for the completeness check nor
    for the report, and its metrics.json is the one `report BAG` gives."""
    import json

    from delayed_arm_sim.report import completeness, report
    from delayed_arm_sim.run.command import RunOptions, run

    def no_read_back(*args, **kwargs):
        raise AssertionError("the bag was read back")

    out = tmp_path / "run"
    with monkeypatch.context() as patched:
        patched.setattr(completeness, "recorded_stamps", no_read_back)
        patched.setattr(report, "load_recording", no_read_back)
        assert run(RunOptions(duration=0.05, out=out, headless=True, progress=False)) == 0
    written = json.loads((out / "metrics.json").read_text())
    assert written["steps"] == 250
    again = report.report(out, tmp_path / "again")
    assert again == written


def test_the_completeness_check_of_written_stamps_names_a_gap():
    tree = _tree(0.002)                       # 10 steps of 0.2 ms
    t = np.arange(10, dtype=np.int64) * 200_000
    written = {"/joint_states": t, "/effort_command": np.delete(t, 3),
               "/clock": t[::5], "/controller/diagnostics": t[::5]}
    from delayed_arm_sim.report.completeness import gaps
    text = gaps(None, tree, 10, recorded=written)
    assert "/effort_command lacks 1 of 10 messages (stamps 0.0006 s)" in text
