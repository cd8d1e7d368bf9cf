"""Transport delays in a whole run (issue 11): rerouting, modes, margin, baselines.

Runs through ``delayed-arm run`` (the ``run`` function; ``--processes`` starts
the installed executables, the relay among them).  Recordings are read back
with ``rosbags`` and the ``mcap`` library, and the delayed copies checked
against the originals in the same bag: the copy stamped t_k must carry the
original of the newest stamp t_j with t_j + d ≤ t_k.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from delayed_arm_sim.run.command import RunOptions, run

sys.path.insert(0, str(Path(__file__).parent))
import experiment_helpers as eh  # noqa: E402

DURATION = 0.4
STEPS = eh.steps_of(DURATION)                       # 2000
TIMING_KEYS = {"wall_time", "real_time_factor"}

#: Every model feature at once, and a loop that stays bounded: feedback one
#: sample late with jitter and 2 % loss, commands now and then one sample late.
MIXED = {
    "feedback_delay": {"ros__parameters": {
        "model": "jitter", "jitter": {"min": 0.0001, "max": 0.0002, "seed": 42},
        "loss": {"probability": 0.02, "seed": 7}}},
    "command_delay": {"ros__parameters": {
        "model": "sinusoid", "amplitude": 0.0002, "frequency": 50.0, "offset": -0.00019,
        "max": 0.001}},
}
ZERO = {name: {"ros__parameters": {"model": "constant", "delay": 0.0}}
        for name in ("feedback_delay", "command_delay")}


def _run(tmp_path_factory, name, sections=None, duration=DURATION, **options):
    base = tmp_path_factory.mktemp(name)
    config = None
    if sections is not None:
        config = base / "params.yaml"
        config.write_text(yaml.safe_dump(sections))
    out = base / "run"
    code = run(RunOptions(config=config, duration=duration, out=out, progress=False,
                          **options))
    metrics_file = out / "metrics.json"
    metrics = json.loads(metrics_file.read_text()) if metrics_file.exists() else {}
    return code, out, {k: v for k, v in metrics.items() if k not in TIMING_KEYS}


@pytest.fixture(scope="module")
def mixed_runs(tmp_path_factory):
    return {mode: _run(tmp_path_factory, mode, MIXED, **{mode: True} if mode != "in_process"
                       else {})
            for mode in ("headless", "in_process", "processes")}


@pytest.mark.ros
@pytest.mark.processes
def test_every_mode_gives_the_same_metrics_with_delays_set(mixed_runs):
    codes = {mode: r[0] for mode, r in mixed_runs.items()}
    assert codes == {"headless": 0, "in_process": 0, "processes": 0}
    metrics = [r[2] for r in mixed_runs.values()]
    assert metrics[0]["steps"] == STEPS
    assert metrics[0] == metrics[1] == metrics[2]


@pytest.mark.ros
@pytest.mark.processes
def test_every_mode_records_the_same_messages_delayed_copies_included(mixed_runs):
    topics = ["/joint_states", "/effort_command", "/feedback_delay/joint_states",
              "/command_delay/effort_command"]
    bags = {mode: eh.loop_messages(r[1], topics) for mode, r in mixed_runs.items()}
    for topic in topics:
        assert len(bags["headless"][topic]) == STEPS, topic
        assert bags["headless"][topic] == bags["in_process"][topic] == \
            bags["processes"][topic], topic


@pytest.mark.ros
@pytest.mark.processes
def test_the_delayed_copies_follow_the_definition(mixed_runs):
    """Stamp t_k, payload of the original of the largest j available at t_k: with
    jitter in [0.1, 0.2) ms that is t_{k-1} unless lost, then older."""
    bag = eh.read_with_rosbags(mixed_runs["in_process"][1])
    states = bag["/joint_states"][1]
    delayed = bag["/feedback_delay/joint_states"][1]
    assert [eh.stamp_ns(m) for _, m in delayed] == [eh.stamp_ns(m) for _, m in states]
    source = []
    for k, (_, m) in enumerate(delayed):
        matches = [j for j, (_, s) in enumerate(states[:k + 1])
                   if np.array_equal(s.position, m.position)
                   and np.array_equal(s.velocity, m.velocity)]
        source.append(matches[-1])
    lags = np.array([k - j for k, j in enumerate(source)])
    assert lags[0] == 0                          # the sample of t_0 until the first arrives
    assert set(lags[1:]) >= {1, 2}               # one sample late, sometimes more (a loss)
    assert np.mean(lags[1:] == 1) > 0.95
    commands = bag["/effort_command"][1]
    released = bag["/command_delay/effort_command"][1]
    late = sum(not np.array_equal(r.effort, c.effort) for (_, r), (_, c)
               in zip(released, commands))
    assert 0 < late < STEPS // 10                # the sinusoid exceeds zero now and then


@pytest.mark.parametrize("mode", ["headless", pytest.param("in_process", marks=pytest.mark.ros)])
def test_zero_delay_is_bit_identical_to_no_relay(tmp_path_factory, mode):
    flag = {"headless": True} if mode == "headless" else {}
    code0, out0, plain = _run(tmp_path_factory, f"plain_{mode}", None, **flag)
    code1, out1, relayed = _run(tmp_path_factory, f"zero_{mode}", ZERO, **flag)
    assert code0 == code1 == 0
    counts = relayed.pop("topic_counts")
    assert counts.pop("/feedback_delay/joint_states") == counts.pop(
        "/command_delay/effort_command") == STEPS
    assert counts == plain.pop("topic_counts")
    assert plain == relayed
    a = eh.loop_messages(out0, ["/joint_states", "/effort_command"])   # each its own run id
    b = eh.loop_messages(out1, ["/joint_states", "/effort_command",
                               "/feedback_delay/joint_states",
                               "/command_delay/effort_command"])
    assert a["/joint_states"] == b["/joint_states"] == b["/feedback_delay/joint_states"]
    assert a["/effort_command"] == b["/effort_command"] == b["/command_delay/effort_command"]


def _feedback(delay):
    return {"feedback_delay": {"ros__parameters": {"model": "constant", "delay": delay}}}


def test_paper_loop_survives_one_sample_and_diverges_at_a_few(tmp_path_factory, capsys):
    code0, _, undelayed = _run(tmp_path_factory, "undelayed", None, duration=2.0,
                               headless=True)
    code1, _, one = _run(tmp_path_factory, "one_sample", _feedback(0.0002), duration=2.0,
                         headless=True)
    assert code0 == code1 == 0
    # bounded near the undelayed error (5.9e-4 and 6.3e-4 rad rms over 1-2 s)
    assert one["rms_tracking_error"] < 1.2 * undelayed["rms_tracking_error"]
    assert one["max_abs_effort_after_1s"] < 1.2 * undelayed["max_abs_effort_after_1s"]
    capsys.readouterr()
    code3, _, _ = _run(tmp_path_factory, "three_samples", _feedback(0.0006), duration=2.0,
                       headless=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert code3 == 1
    assert len(err) == 1 and err[0].startswith("delayed-arm run: plant diverged at t = ")


@pytest.mark.parametrize("law", ["pd_gravity", "computed_torque"])
def test_baselines_track_the_paper_reference_with_bounded_torque(tmp_path_factory, law):
    sections = {"controller": {"ros__parameters": {"law": law}}}
    code, _, m = _run(tmp_path_factory, law, sections, duration=2.0, headless=True)
    assert code == 0
    assert m["rms_tracking_error"] < 5e-3
    assert m["max_abs_effort_after_1s"] < 20.0


@pytest.mark.ros
def test_the_controller_node_runs_a_baseline_as_headless_does(tmp_path_factory):
    sections = {"controller": {"ros__parameters": {"law": "computed_torque"}},
                **_feedback(0.0002)}
    runs = [_run(tmp_path_factory, f"ct_{mode}", sections, **flag)
            for mode, flag in (("headless", {"headless": True}), ("in_process", {}))]
    assert runs[0][0] == runs[1][0] == 0
    assert runs[0][2] == runs[1][2]


@pytest.mark.ros
@pytest.mark.processes
def test_evaluate_for_sweeps_sees_the_relays(mixed_runs):
    """``headless.evaluate`` (the sweep's entry, no bag) runs the same delayed loop."""
    from delayed_arm_sim.core.params import parameter_tree
    from delayed_arm_sim.run.headless import evaluate

    metrics = evaluate(parameter_tree(MIXED), DURATION)
    recorded = mixed_runs["headless"][2]
    assert metrics["status"] == "ok"
    for key in ("rms_tracking_error", "max_tracking_error", "max_abs_effort", "steps"):
        assert metrics[key] == recorded[key], key
    plain = evaluate(parameter_tree(), DURATION)
    assert plain["rms_tracking_error"] != metrics["rms_tracking_error"]


def test_a_bad_relay_parameter_is_one_line_before_anything_starts(tmp_path, capsys):
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump({"command_delay": {"ros__parameters": {
        "model": "jitter", "jitter": {"min": 0.002, "max": 0.001}}}}))
    code = run(RunOptions(config=config, duration=0.1, out=tmp_path / "run", progress=False))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not (tmp_path / "run").exists()
    assert err == ["delayed-arm run: command_delay.jitter.max: must be at least "
                   "jitter.min (0.002), got 0.001"]
