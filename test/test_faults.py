"""Faults and bad inputs that must lose nothing and hang nothing.

Each test is one row of a table in docs/FAULTS.md.  The processes are the
installed ones (``make install``); runs are kept to fractions of a second of
simulated time so the file stays cheap on a loaded two-core machine.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from delayed_arm_sim.bag import BagWriter
from delayed_arm_sim.core.params import ParameterError, parameter_tree
from delayed_arm_sim.report import completeness
from delayed_arm_sim.run.output import OutputError, prepare_output
from delayed_arm_sim.ros import isolation
from delayed_arm_sim.interface.cdr import ClockEncoder, JointStateEncoder
from delayed_arm_sim.interface.topics import JOINT_NAMES, LOOP_TOPICS

sys.path.insert(0, str(Path(__file__).parent))
import experiment_helpers as eh  # noqa: E402

T_S = eh.T_S_NS


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def node_lines(stderr: str) -> list[str]:
    """The command's own lines (the nodes' ROS log lines go to stderr too)."""
    return [line for line in stderr.splitlines() if line.startswith("delayed-arm")]


# ------------------------------------------------------- 1: one message, bounded work


@pytest.mark.ros
@pytest.mark.processes
def test_a_clock_far_in_the_future_costs_the_reference_a_bounded_number_of_messages(tmp_path):
    """/clock with sec = 2**31 - 1 from another node: the reference publishes at
    most lookahead + 0.1 s of samples more, and still stops on SIGINT at once."""
    import rclpy
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory

    from delayed_arm_sim.ros.executor import make_executor
    from delayed_arm_sim.interface.topics import CLOCK, REFERENCE
    from delayed_arm_sim.ros.qos import loop_qos

    params = write(tmp_path / "p.yaml", "reference:\n  ros__parameters:\n"
                                        "    preview_points: 10\n    lookahead: 0.01\n")
    child = subprocess.Popen([str(eh.EXECUTABLES_DIR / "reference"), "--ros-args",
                              "--params-file", str(params)], env=eh.cli_env(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("intruder", context=context)
    executor = make_executor([node], context=context)
    received = []
    try:
        node.create_subscription(JointTrajectory, REFERENCE, received.append, loop_qos())
        clock = node.create_publisher(Clock, CLOCK, loop_qos())

        def spin_until(condition, timeout=20.0):
            deadline = time.monotonic() + timeout
            while not condition() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            return condition()

        # lookahead 10 ms = 50 samples = 5 messages of 10, then the first clock
        assert spin_until(lambda: len(received) >= 5 and clock.get_subscription_count() >= 1)
        assert spin_until(lambda: False, timeout=0.3) is False       # let it settle
        before = len(received)
        msg = Clock()
        msg.clock.sec = 2**31 - 1
        clock.publish(msg)
        assert spin_until(lambda: len(received) > before)          # it answers: count
        spin_until(lambda: False, timeout=1.5)                     # 1.5 s of answers
        extra = len(received) - before
        # at most lookahead + CATCH_UP = 10 ms + 100 ms = 55 messages of 2 ms (+1 rounding);
        # before the fix: one message per 2 ms of the 68 years up to 2**31 s
        assert 0 < extra <= 56, extra
        child.send_signal(signal.SIGINT)
        _, stderr = child.communicate(timeout=10)
        assert child.returncode == 0, stderr
        assert "Traceback" not in stderr
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


# --------------------------------------------------------------- 3: orphans


@pytest.mark.processes
def test_children_die_with_a_killed_parent_and_hold_the_domain_id_until_then(tmp_path):
    with eh.recording_run(tmp_path / "o", "--processes") as (proc, descendants):
        children = [c for c in descendants if eh.node_executable(c)]
        assert len(children) == 4, children
        domain = str(eh.domain_of(children[0].pid))
        proc.kill()                                     # kill -9: no cleanup runs
        proc.wait(timeout=10)
        deadline = time.monotonic() + 15
        while any(c.alive() for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [c for c in children if c.alive()] == []
        # every process of that run has ended: its id is free again
        fd = os.open(isolation.LOCK_DIR / f"{domain}.lock", os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)


def test_a_child_holding_the_lock_keeps_the_id_claimed(tmp_path):
    """The lock is inherited: while a child of a run lives, no run takes its id."""
    claim = isolation.claim_domain_id(start=0, directory=tmp_path / "locks")
    child = subprocess.Popen(["sleep", "30"], pass_fds=(claim.fileno(),))
    try:
        claim.release()                                  # the parent is gone, the child is not
        second = isolation.claim_domain_id(start=0, directory=tmp_path / "locks")
        assert second.domain_id != claim.domain_id
        second.release()
    finally:
        child.kill()
        child.wait()
    third = isolation.claim_domain_id(start=0, directory=tmp_path / "locks")
    assert third.domain_id == claim.domain_id
    third.release()


# ------------------------------------------------------------ 7: the lock directory


def test_a_symlinked_lock_file_is_neither_followed_nor_truncated(tmp_path):
    locks = tmp_path / "locks"
    locks.mkdir(mode=0o700)
    victim = write(tmp_path / "victim.txt", "precious")
    for domain_id in isolation.DOMAIN_IDS:
        (locks / f"{domain_id}.lock").symlink_to(victim)
    with pytest.raises(RuntimeError, match="symlink"):
        isolation.claim_domain_id(start=0, directory=locks)
    assert victim.read_text() == "precious"


def test_an_existing_lock_file_is_not_truncated(tmp_path):
    locks = tmp_path / "locks"
    locks.mkdir(mode=0o700)
    write(locks / "1.lock", "content")
    claim = isolation.claim_domain_id(start=0, directory=locks)
    claim.release()
    assert (locks / "1.lock").read_text() == "content"


def test_the_lock_directory_is_made_private_and_a_foreign_or_linked_one_refused(tmp_path):
    fresh = tmp_path / "fresh"
    isolation.claim_domain_id(directory=fresh).release()
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o700
    loose = tmp_path / "loose"
    loose.mkdir(mode=0o777)
    os.chmod(loose, 0o777)
    isolation.claim_domain_id(directory=loose).release()
    assert stat.S_IMODE(loose.stat().st_mode) == 0o700
    link = tmp_path / "link"
    link.symlink_to(fresh)
    with pytest.raises(RuntimeError, match="not a directory"):
        isolation.claim_domain_id(directory=link)
    if os.getuid() == 0:
        foreign = tmp_path / "foreign"
        foreign.mkdir(mode=0o700)
        os.chown(foreign, 65534, 65534)
        with pytest.raises(RuntimeError, match="belongs to uid 65534"):
            isolation.claim_domain_id(directory=foreign)


# ------------------------------------------------------- 2, 10: --force and --out


def _run_files(out: Path) -> dict:
    return {p.name: p.read_bytes() for p in out.iterdir()}


@pytest.mark.processes
def test_force_through_a_symlink_replaces_the_run_it_points_to(tmp_path):
    real = tmp_path / "earlier"
    first = eh.run_cli("run", "--headless", "--duration", "0.1", "--out", real, "--no-progress")
    assert first.returncode == 0, first.stderr
    link = tmp_path / "latest"
    link.symlink_to(real)
    again = eh.run_cli("run", "--headless", "--duration", "0.2", "--out", link,
                       "--no-progress", "--force")
    assert again.returncode == 0, again.stderr
    assert link.is_symlink()
    assert json.loads((real / "metrics.json").read_text())["steps"] == eh.steps_of(0.2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["earlier", "latest"]   # no leftovers


@pytest.mark.processes
def test_force_keeps_the_old_run_when_nothing_can_be_written_beside_it(tmp_path, monkeypatch):
    out = tmp_path / "out"
    first = eh.run_cli("run", "--headless", "--duration", "0.1", "--out", out, "--no-progress")
    assert first.returncode == 0, first.stderr
    before = _run_files(out)

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr("tempfile.mkdtemp", refuse)    # a read-only parent, even for root
    with pytest.raises(OutputError, match="the old run is kept"):
        prepare_output(out, replace=True)
    assert _run_files(out) == before


@pytest.mark.processes
def test_force_leaves_the_old_run_whole_until_the_new_one_is_in_place(tmp_path):
    out = tmp_path / "out"
    first = eh.run_cli("run", "--headless", "--duration", "0.1", "--out", out, "--no-progress")
    assert first.returncode == 0, first.stderr
    before = _run_files(out)
    plan = prepare_output(out, replace=True)
    assert plan.write_dir != out and plan.write_dir.name == out.name
    assert _run_files(out) == before                    # nothing removed yet
    plan.abort()
    assert _run_files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.processes
def test_an_existing_empty_out_keeps_its_mode(tmp_path):
    out = tmp_path / "private"
    out.mkdir()
    os.chmod(out, 0o2700)                               # private, setgid
    inode = out.stat().st_ino
    result = eh.run_cli("run", "--headless", "--duration", "0.1", "--out", out, "--no-progress")
    assert result.returncode == 0, result.stderr
    assert stat.S_IMODE(out.stat().st_mode) == 0o2700
    assert out.stat().st_ino == inode
    assert (out / "metadata.yaml").exists()


# ------------------------------------------------------------ 4: completeness


def _bag(path: Path, stamps: dict) -> Path:
    writer = BagWriter(path)
    states = JointStateEncoder(JOINT_NAMES)
    clocks = ClockEncoder()
    for topic in stamps:
        writer.add_topic(topic, LOOP_TOPICS[topic])
    for topic, times in stamps.items():
        for t in times:
            data = (clocks.encode(t) if topic == "/clock"
                    else states.encode(t, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
            writer.write(topic, data, t)
    writer.close()
    return path


def _tree(duration_s: float) -> dict:
    tree = parameter_tree()
    tree["plant"]["duration"] = duration_s
    return tree


def test_a_complete_recording_passes_the_check(tmp_path):
    steps = 20                                     # 4 ms: /clock at 0, 5, 10, 15
    bag = _bag(tmp_path / "b", {
        "/joint_states": [k * T_S for k in range(steps)],
        "/effort_command": [k * T_S for k in range(steps)],
        "/clock": [k * T_S for k in range(0, steps, 5)],
        "/controller/diagnostics": [k * T_S for k in range(0, steps, 5)],
    })
    assert completeness.gaps(bag, _tree(steps * T_S / 1e9), steps) is None


def test_a_gap_names_the_topic_and_the_missing_stamps(tmp_path):
    steps = 20
    bag = _bag(tmp_path / "b", {
        "/joint_states": [k * T_S for k in range(steps) if k != 7],
        "/effort_command": [k * T_S for k in range(steps)] + [3 * T_S],    # a duplicate
        "/clock": [0, 10 * T_S, 15 * T_S],
        "/controller/diagnostics": [k * T_S for k in range(0, steps, 5)],
    })
    text = completeness.gaps(bag, _tree(steps * T_S / 1e9), steps)
    assert text.startswith("the recording is incomplete: ")
    assert "/joint_states lacks 1 of 20 messages (stamps 0.0014 s)" in text
    assert "/clock lacks 1 of 4 messages (stamps 0.0010 s)" in text
    assert "/effort_command holds 1 messages the loop did not send (stamps 0.0006 s)" in text
    assert "diagnostics" not in text


def test_an_unfinished_run_is_checked_up_to_its_last_sample(tmp_path):
    """Stopped by a signal after 10 of 20 steps: what came before must be whole."""
    bag = _bag(tmp_path / "b", {
        "/joint_states": [k * T_S for k in range(11)],
        "/effort_command": [k * T_S for k in range(10)],
        "/clock": [0, 5 * T_S, 10 * T_S],
        "/controller/diagnostics": [0, 5 * T_S],
    })
    assert completeness.gaps(bag, _tree(20 * T_S / 1e9), 10, finished=False) is None
    holed = _bag(tmp_path / "h", {
        "/joint_states": [k * T_S for k in range(11) if k != 4],
        "/effort_command": [k * T_S for k in range(10)],
        "/clock": [0, 5 * T_S, 10 * T_S],
        "/controller/diagnostics": [0, 5 * T_S],
    })
    assert "stamps 0.0008 s" in completeness.gaps(holed, _tree(20 * T_S / 1e9), 10,
                                                   finished=False)


@pytest.mark.processes
def test_two_processes_runs_at_once_record_everything_and_match_a_lone_run(tmp_path):
    """The load test: two `--processes` runs at once, two rounds.  Every run exits
    0 (it has checked its own recording against the loop's counts), every
    recording read back independently holds every stamp, and every metric
    equals a lone run's."""
    duration = 0.5
    lone = eh.run_cli("run", "--headless", "--duration", duration, "--out", tmp_path / "lone",
                      "--no-progress")
    assert lone.returncode == 0, lone.stderr
    expected = json.loads((tmp_path / "lone" / "metrics.json").read_text())
    keys = ["steps", "rms_tracking_error", "max_tracking_error", "max_abs_effort"]
    steps = eh.steps_of(duration)
    for round_ in range(2):
        outs = [tmp_path / f"r{round_}{side}" for side in "AB"]
        procs = [eh.start_cli("run", "--processes", "--duration", duration, "--out", out,
                              "--no-progress") for out in outs]
        try:
            results = [proc.communicate(timeout=180) for proc in procs]
        finally:
            for proc in procs:
                eh.kill_all(proc)
        for proc, (_, stderr), out in zip(procs, results, outs):
            assert proc.returncode == 0, stderr
            recorded = eh.read_with_rosbags(out)
            for topic, every in (("/joint_states", 1), ("/effort_command", 1), ("/clock", 5),
                                 ("/controller/diagnostics", eh.DIAGNOSTICS_EVERY)):
                stamps = [t for t, _ in recorded[topic][1]]
                assert stamps == [k * T_S for k in range(0, steps, every)], (out, topic)
            got = json.loads((out / "metrics.json").read_text())
            assert {k: got[k] for k in keys} == {k: expected[k] for k in keys}, out


# ---------------------------------------------------------- 5: no 30 s stalls


@pytest.mark.processes
def test_a_diverging_law_is_reported_as_divergence_at_once(tmp_path):
    """The first non-finite command ends the run as divergence: a plant that waited
    for a finite one would end it after command_timeout_limit, in a line saying so."""
    cfg = write(tmp_path / "c.yaml", "controller:\n  ros__parameters:\n    beta: 1.0e300\n")
    result = eh.run_cli("run", "--config", cfg, "--duration", "1", "--out", tmp_path / "o",
                        "--no-progress")
    assert result.returncode == 1
    (line,) = node_lines(result.stderr)
    assert "diverged" in line and "/effort_command" not in line.split("diverged")[0], line
    assert (tmp_path / "o" / "metadata.yaml").exists()  # the bag is kept


def run_with_config(tmp_path, text, *args, **kwargs):
    """``delayed-arm run --config`` of a file holding ``text``, into tmp_path/o:
    (the file, the finished process)."""
    cfg = write(tmp_path / "c.yaml", text)
    return cfg, eh.run_cli("run", "--config", cfg, *args, "--out", tmp_path / "o",
                           "--no-progress", **kwargs)


@pytest.mark.processes
def test_a_lookahead_beyond_ten_seconds_runs(tmp_path):
    _, result = run_with_config(tmp_path, "reference:\n  ros__parameters:\n    lookahead: 12.0\n",
                                "--duration", "0.05", timeout=60)
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["steps"] == \
        eh.steps_of(0.05)


@pytest.mark.processes
@pytest.mark.parametrize("text, needle", [
    ("reference:\n  ros__parameters:\n    lookahead: 41.0\n", "lookahead: must be at most"),
    ("reference:\n  ros__parameters:\n    preview_points: 200001\n",
     "preview_points: must be an integer >= 1 and <= 200000"),
])
def test_reference_bounds_are_refused_in_one_line(tmp_path, text, needle):
    _, result = run_with_config(tmp_path, text, "--duration", "0.05")
    assert result.returncode == 2
    assert needle in eh.one_line(result.stderr)
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------- 8, 13: bad input, one line


@pytest.mark.processes
@pytest.mark.parametrize("args, needle", [
    (["--duration", "1e300"], "--duration: must be positive and at most"),
    (["--duration", "0.00025"], "not a whole number of control periods"),
])
def test_bad_durations_are_one_line(tmp_path, args, needle):
    result = eh.run_cli("run", "--headless", *args, "--out", tmp_path / "o", "--no-progress")
    assert result.returncode == 2
    line = eh.one_line(result.stderr)
    assert needle in line
    assert not (tmp_path / "o").exists()


@pytest.mark.processes
def test_a_duration_that_is_not_a_multiple_of_t_s_names_the_nearest_ones(tmp_path):
    result = eh.run_cli("run", "--headless", "--duration", "0.00025", "--out", tmp_path / "o",
                        "--no-progress")
    assert "use 0.0002 or 0.0004" in eh.one_line(result.stderr)


@pytest.mark.processes
def test_a_config_that_turns_lockstep_off_is_refused(tmp_path):
    cfg, result = run_with_config(tmp_path, "plant:\n  ros__parameters:\n    lockstep: false\n",
                                  "--headless", "--duration", "0.1")
    assert result.returncode == 2
    line = eh.one_line(result.stderr)
    assert "plant.lockstep: delayed-arm run is always lockstep" in line and str(cfg) in line
    assert not (tmp_path / "o").exists()


@pytest.mark.processes
def test_the_configs_duration_is_the_runs_unless_duration_is_given(tmp_path):
    cfg = write(tmp_path / "c.yaml", "plant:\n  ros__parameters:\n    duration: 0.01\n")
    for extra, steps in (([], 50), (["--duration", "0.02"], 100)):
        out = tmp_path / f"o{steps}"
        result = eh.run_cli("run", "--headless", "--no-bag", "--config", cfg, *extra,
                            "--out", out, "--no-progress")
        assert result.returncode == 0, result.stderr
        assert json.loads((out / "metrics.json").read_text())["steps"] == steps


@pytest.mark.processes
@pytest.mark.parametrize("text, where", [
    ("/**:\n  ros__parameters:\n    expected_recorders: 3\n", "/**.expected_recorders"),
    ("controller:\n  ros__parameters:\n    expected_recorders: 2\n",
     "controller.expected_recorders"),
])
def test_expected_recorders_in_the_config_is_the_runs_and_a_note_says_so(tmp_path, text, where):
    _, result = run_with_config(tmp_path, text, "--headless", "--no-bag", "--duration", "0.01")
    assert result.returncode == 0, result.stderr
    notes = [line for line in result.stderr.splitlines() if "note:" in line]
    assert len(notes) == 1 and where in notes[0] and "not used" in notes[0]


@pytest.mark.processes
def test_a_runs_own_params_yaml_runs_again(tmp_path):
    first = eh.run_cli("run", "--headless", "--no-bag", "--duration", "0.01",
                       "--out", tmp_path / "a", "--no-progress")
    assert first.returncode == 0, first.stderr
    again = eh.run_cli("run", "--headless", "--no-bag", "--config", tmp_path / "a" / "params.yaml",
                       "--out", tmp_path / "b", "--no-progress")
    assert again.returncode == 0 and "note:" not in again.stderr, again.stderr
    a, b = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in "ab")
    assert a["steps"] == b["steps"] == 50
    assert a["rms_tracking_error"] == b["rms_tracking_error"]


@pytest.mark.processes
def test_unknown_ros_arguments_to_a_node_are_one_line():
    result = subprocess.run([str(eh.EXECUTABLES_DIR / "plant"), "--ros-args", "--foo"],
                            env=eh.cli_env(), capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("plant: cannot start:"), result.stderr
    assert "--foo" in lines[0]


# Points of the start, each one reached before the signal is sent: the command
# importing its modules (numpy's core loaded), the run holding its domain id
# (its own handler in place), the in-process nodes starting (rclpy loaded).
STARTING = {
    "importing": lambda pid: eh.has_loaded(pid, "_multiarray_umath"),
    "domain-claimed": lambda pid: any(f.parent == isolation.LOCK_DIR for f in eh.open_files(pid)),
    "starting-nodes": lambda pid: eh.has_loaded(pid, "_rclpy_pybind11"),
}


@pytest.mark.processes
@pytest.mark.parametrize("phase", STARTING)
def test_ctrl_c_at_the_start_is_one_line(tmp_path, phase):
    proc = eh.start_cli("run", "--duration", "5", "--out", tmp_path / "o", "--no-progress")
    try:
        eh.wait_for(lambda: STARTING[phase](proc.pid), phase, proc)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        eh.kill_all(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr, stderr
    assert node_lines(stderr)[-1].startswith("delayed-arm"), stderr


# ----------------------------------------------------------- 11: messages that mislead


@pytest.mark.processes
def test_a_plant_killed_by_a_signal_is_named_so(tmp_path):
    with eh.recording_run(tmp_path / "o", "--processes") as (proc, children):
        (plant,) = [c for c in children if eh.node_executable(c) == "plant"]
        os.kill(plant.pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert node_lines(stderr) == ["delayed-arm run: plant was killed by SIGKILL"], stderr
    assert (tmp_path / "o" / "metadata.yaml").exists()            # the bag is finished


@pytest.mark.processes
def test_sigterm_before_any_bag_does_not_claim_one(tmp_path):
    proc = eh.start_cli("run", "--processes", "--duration", "5", "--out", tmp_path / "o",
                        "--no-progress")
    # once the run has its children, before the recorder has written anything
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if any(eh.node_executable(c) for c in eh.descendants(proc.pid)):
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    line = node_lines(stderr)[-1]
    if list((tmp_path / "o").glob("*.mcap")):
        assert line == "delayed-arm run: interrupted; the bag holds what was recorded"
    else:
        assert "no bag was written" in line, stderr


def test_params_yaml_is_whole_or_absent(tmp_path):
    """install_file writes beside and renames: a failure leaves no empty params.yaml."""
    from delayed_arm_sim.run.output import install_file
    src = write(tmp_path / "src.yaml", "a: 1\n")
    blocked = tmp_path / "dst"
    blocked.mkdir()
    (blocked / "params.yaml").mkdir()                  # the rename cannot replace a directory
    with pytest.raises(OutputError, match="params.yaml: cannot write"):
        install_file(src, blocked / "params.yaml")
    assert sorted(p.name for p in blocked.iterdir()) == ["params.yaml"]
    install_file(src, tmp_path / "params.yaml")
    assert (tmp_path / "params.yaml").read_text() == "a: 1\n"


def test_experiment_tree_refuses_before_touching_anything():
    from delayed_arm_sim.run.command import RunOptions, experiment_tree
    with pytest.raises(ParameterError, match="--duration"):
        experiment_tree(RunOptions(duration=float("inf")))
