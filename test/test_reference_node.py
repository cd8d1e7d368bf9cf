"""The ``reference`` node in-process on real rclpy/DDS (issue 3, reference).

A probe reads ``/reference`` and publishes ``/clock``.  Each message must carry
``preview_points`` samples of the control grid T_s apart, equal to
``ReferenceTrajectory`` (the core) at those times, and the published samples
must stay ``lookahead`` of simulated time ahead of the latest ``/clock``.
"""

from __future__ import annotations

import math

import pytest
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from delayed_arm_sim.interface.topics import CLOCK, REFERENCE, stamp_to_ns
from reference_gen.reference import ReferenceTrajectory
from reference_gen.reference_node import ReferenceNode

from ros_node_helpers import core_config, set_stamp

pytestmark = pytest.mark.ros

T_S_NS = 200_000
P = 10                                  # preview_points in these tests
LOOKAHEAD_NS = 1_000_000                # 1 ms = 5 control periods
PARAMS = {"preview_points": P, "lookahead": 0.001}


def duration_ns(d):
    return d.sec * 1_000_000_000 + d.nanosec


class Loop:
    def __init__(self, h, params=PARAMS):
        self.h = h
        self.msgs = h.subscribe(JointTrajectory, REFERENCE)
        self.clock = h.publisher(Clock, CLOCK)
        self.node = h.make(ReferenceNode, params)
        self.core = ReferenceTrajectory(core_config("reference", params))
        h.wait_matched(self.clock)
        h.spin_until(lambda: self.msgs, "the first /reference message")

    def tick(self, t_ns, expected_messages):
        msg = Clock()
        set_stamp(msg.clock, t_ns)
        self.clock.publish(msg)
        self.h.spin_until(lambda: self.node.clock_ns == t_ns, f"/clock {t_ns} ns taken")
        self.h.spin_until(lambda: len(self.msgs) >= expected_messages,
                          f"{expected_messages} /reference messages after /clock {t_ns} ns")

    def covered_until_ns(self):
        """End of the published samples: the last message's last point + T_s."""
        last = self.msgs[-1]
        return (stamp_to_ns(last.header.stamp)
                + duration_ns(last.points[-1].time_from_start) + T_S_NS)


def check_message(msg, first_step, core, points=P):
    assert stamp_to_ns(msg.header.stamp) == first_step * T_S_NS
    assert list(msg.joint_names) == ["joint1", "joint2"]
    assert len(msg.points) == points
    for j, point in enumerate(msg.points):
        assert duration_ns(point.time_from_start) == j * T_S_NS
        y, yd, ydd = core.at_step(first_step + j)
        assert list(point.positions) == list(y)                # exact: the node is a shell
        assert list(point.velocities) == list(yd)
        assert list(point.accelerations) == list(ydd)


def test_first_message_holds_the_core_samples_from_t0_with_preview(h):
    loop = Loop(h)
    assert len(loop.msgs) == 1 and loop.node.next_step == P   # 10 samples cover 1 ms
    check_message(loop.msgs[0], 0, loop.core)
    # and the core is the paper's y_r = [1.5 sin t, 1.5 cos t] (independent check)
    for j, point in enumerate(loop.msgs[0].points):
        t = j * T_S_NS / 1e9
        assert point.positions[0] == pytest.approx(1.5 * math.sin(t), abs=1e-15)
        assert point.positions[1] == pytest.approx(1.5 * math.cos(t), abs=1e-15)
        assert point.velocities[0] == pytest.approx(1.5 * math.cos(t), abs=1e-15)
        assert point.velocities[1] == pytest.approx(-1.5 * math.sin(t), abs=1e-15)
        assert point.accelerations[0] == pytest.approx(-1.5 * math.sin(t), abs=1e-15)
        assert point.accelerations[1] == pytest.approx(-1.5 * math.cos(t), abs=1e-15)


def test_clock_keeps_the_samples_lookahead_ahead(h):
    loop = Loop(h)
    # /clock t -> the chunks needed so that samples reach t + 1 ms, chunks of 10 · 0.2 ms = 2 ms:
    #   t = 0.4 ms: 1.4 ms <= 2 ms, still 1 message;  t = 1.5 ms: 2.5 ms -> 2 messages;
    #   t = 3.1 ms: 4.1 ms -> 3;  t = 10.2 ms: 11.2 ms -> 6 (a jump: 3 chunks at once)
    for t_ns, expected in ((400_000, 1), (1_500_000, 2), (3_100_000, 3), (10_200_000, 6)):
        loop.tick(t_ns, expected)
        assert len(loop.msgs) == expected
        assert loop.covered_until_ns() >= t_ns + LOOKAHEAD_NS
        # no more than needed: the last chunk starts before the horizon
        assert stamp_to_ns(loop.msgs[-1].header.stamp) < t_ns + LOOKAHEAD_NS
    for i, msg in enumerate(loop.msgs):                  # contiguous, each the core's
        check_message(msg, i * P, loop.core)
    assert loop.node.next_step == 6 * P


def test_single_point_messages_and_other_signal_parameters(h):
    params = {"preview_points": 1, "lookahead": 0.0006,
              "amplitude": [0.5, 2.0], "frequency": [3.0, 0.5],
              "phase": [0.25, -1.0], "offset": [0.1, -0.3]}
    loop = Loop(h, params)
    h.spin_until(lambda: len(loop.msgs) >= 3, "3 single-point messages")
    loop.tick(400_000, 5)                               # horizon 1.0 ms: steps 0..4
    assert len(loop.msgs) == 5
    for k, msg in enumerate(loop.msgs):
        check_message(msg, k, loop.core, points=1)
        t = k * T_S_NS / 1e9
        assert msg.points[0].positions[0] == pytest.approx(0.1 + 0.5 * math.sin(3 * t + 0.25),
                                                           abs=1e-15)
        assert msg.points[0].velocities[1] == pytest.approx(2.0 * 0.5 * math.cos(0.5 * t - 1),
                                                            abs=1e-15)
