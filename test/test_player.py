"""The ``player`` node and ``delayed-arm play``.

A bag written here (stamps 20 ms apart) is replayed at rate 2 to a probe: the
probe must get every message, in order, and the player must publish none
before its time (its start + recorded offset / rate).  Lateness, which a loaded
machine adds, is bounded only by what rate 1 would take: the replay must end
sooner than that.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delayed_arm_sim.bag import BagWriter
from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim import cli
from delayed_arm_sim import play as play_cli
from delayed_arm_sim.nodes.player_node import Player
from delayed_arm_sim.interface.topics import CLOCK, JOINT_STATES, stamp_to_ns
from delayed_arm_sim.ros.qos import loop_qos
from ros_node_helpers import set_stamp


STEP = 20_000_000                       # 20 ms of recorded time between samples
N = 26
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def bag(tmp_path):
    writer = BagWriter(tmp_path / "rec")
    writer.add_topic(CLOCK, "rosgraph_msgs/msg/Clock")
    writer.add_topic(JOINT_STATES, "sensor_msgs/msg/JointState")
    for k in range(N):
        t = 2_000_000_000 + k * STEP
        clock = Clock()
        set_stamp(clock.clock, t)
        writer.write(CLOCK, serialize_message(clock), t)
        state = JointState()
        set_stamp(state.header.stamp, t)
        state.name = ["joint1", "joint2"]
        state.position = [float(k), 0.0]
        state.velocity = [0.0, 0.0]
        state.effort = [0.0, 0.0]
        writer.write(JOINT_STATES, serialize_message(state), t)
    writer.close()
    return tmp_path / "rec"


def _timed(publisher, times):
    """The real publish, with the wall time of each call noted."""
    publish = publisher.publish

    def timed_publish(data):
        times.append(time.monotonic())
        publish(data)

    return timed_publish


@pytest.mark.ros
def test_replays_in_order_with_scaled_spacing(h, bag):
    rate = 2.0
    player = h.add(Player(bag=str(bag), rate=rate, wait_for_subscribers=1, context=h.context))
    published = []
    for publisher in player._publishers_by_topic.values():
        publisher.publish = _timed(publisher, published)
    arrivals, clocks = [], []
    h.probe.create_subscription(
        JointState, JOINT_STATES, lambda m: arrivals.append((time.monotonic(), m)), loop_qos())
    h.probe.create_subscription(Clock, CLOCK, clocks.append, loop_qos())
    h.spin_until(lambda: all(p.get_subscription_count() for p in
                             player._publishers_by_topic.values()), "the probe's subscriptions")
    thread = threading.Thread(target=player.run)
    started = time.monotonic()              # the player starts its clock after this
    thread.start()
    try:
        h.spin_until(lambda: len(arrivals) == N and len(clocks) == N, "the replay", timeout=20)
    finally:
        thread.join(timeout=20)
    assert not thread.is_alive() and player.published == 2 * N
    assert [m.position[0] for _, m in arrivals] == [float(k) for k in range(N)]
    assert [stamp_to_ns(m.header.stamp) for _, m in arrivals] == [
        2_000_000_000 + k * STEP for k in range(N)]
    assert [stamp_to_ns(c.clock) for c in clocks] == [2_000_000_000 + k * STEP for k in range(N)]
    # messages go out in log-time order (/clock, /joint_states of one stamp alike),
    # none before its offset / rate from the start (a loaded machine only delays them)
    assert len(published) == 2 * N
    due = [started + (i // 2) * STEP / 1e9 / rate for i in range(2 * N)]
    early = [round(d - t, 4) for t, d in zip(published, due) if t < d - 0.001]
    assert not early, f"published before their time by {early} s"
    # and faster than rate 1, which would take (N - 1) STEP from the first to the last
    assert published[-1] - published[0] < (N - 1) * STEP / 1e9


@pytest.mark.ros
def test_topic_selection_and_loop_until_shutdown(bag):
    context = rclpy.Context()
    rclpy.init(context=context)
    player = Player(bag=str(bag), rate=50.0, topics=[CLOCK], loop=True, context=context)
    try:
        assert player.topics == [CLOCK]
        thread = threading.Thread(target=player.run)
        thread.start()
        deadline = time.monotonic() + 20
        while player.published < 3 * N and time.monotonic() < deadline:
            time.sleep(0.01)
        context.shutdown()                  # what SIGINT does
        thread.join(timeout=10)
        assert not thread.is_alive()
        assert player.published >= 3 * N    # went round at least three times
    finally:
        player.destroy_node()
        context.try_shutdown()


@pytest.mark.ros
@pytest.mark.parametrize("kwargs, message", [
    ({"rate": 0.0}, "rate: must be > 0"),
    ({"rate": -2.0}, "rate: must be > 0"),
    ({"topics": ["/nope"]}, "parameter 'topics': /nope is not in bag"),
    ({"wait_for_subscribers": -1}, "wait_for_subscribers: must be an integer >= 0"),
])
def test_bad_parameters_are_one_line(h, bag, kwargs, message):
    with pytest.raises(ParameterError) as err:
        Player(bag=str(bag), context=h.context, **kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


def _parse(argv):
    return cli.build_parser().parse_args(["play", *argv])


@pytest.mark.ros
def test_cli_bad_bag_exits_2_with_one_line(tmp_path, capsys):
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    assert play_cli.main_from_args(_parse([str(tmp_path / "x.mcap")])) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        f"delayed-arm play: error: parameter 'bag': {tmp_path / 'x.mcap'} is not an MCAP file"]
    assert play_cli.main_from_args(_parse([str(tmp_path / "missing")])) == 2
    assert "does not exist" in capsys.readouterr().err


def test_cli_arguments(bag):
    args = _parse([str(bag), "--rate", "2.5", "--topics", CLOCK, JOINT_STATES, "--loop"])
    assert (args.rate, args.topics, args.loop, args.wait_for_subscribers) == (
        2.5, [CLOCK, JOINT_STATES], True, 0)
    with pytest.raises(SystemExit):
        _parse([str(bag), "--rate", "0"])


@pytest.mark.ros
def test_cli_plays_a_bag(bag):
    assert play_cli.main_from_args(_parse([str(bag), "--rate", "100"])) == 0


@pytest.mark.processes
def test_node_executable_refuses_missing_bag():
    env = dict(os.environ, PYTHONPATH=str(REPO))
    result = subprocess.run(
        [sys.executable, "-m", "delayed_arm_sim.nodes.player_node", "--ros-args",
         "-p", "bag:=/no/such/bag"],
        env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "player: error: parameter 'bag': bag /no/such/bag does not exist"]


@pytest.mark.ros
def test_empty_bag_ends_at_once_even_looping(h, tmp_path):
    writer = BagWriter(tmp_path / "empty")
    writer.add_topic(CLOCK, "rosgraph_msgs/msg/Clock")
    writer.close()
    player = h.add(Player(bag=str(tmp_path / "empty"), loop=True, wait_for_subscribers=5,
                          context=h.context))
    assert player.run() == 0
