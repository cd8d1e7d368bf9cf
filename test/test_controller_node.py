"""The ``controller`` node in-process on real rclpy/DDS (issue 3, "The nodes in-process").

A probe hand-feeds ``/joint_states`` and ``/reference`` and reads
``/effort_command`` and ``/controller/diagnostics``.  The law itself is checked
against hand-worked numbers elsewhere; here the node must be an exact shell
over ``law_interface.Controller``: the same good samples in, bit-identical u
and diagnostics out, and bad samples never reach it.
"""

from __future__ import annotations

import math

import pytest
from rclpy.serialization import serialize_message
from builtin_interfaces.msg import Duration
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from adaptive_nn_controller.controller_node import ControllerNode
from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
from delayed_arm_sim.core.law_interface import Controller
from delayed_arm_sim.interface.topics import (
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_STATES,
    LOOP_TOPICS,
    REFERENCE,
    stamp_to_ns,
)

from ros_node_helpers import core_config, set_stamp

pytestmark = pytest.mark.ros

T_S_NS = 200_000

#: Hand-picked plant samples k = 0..5 (q, q̇) and reference samples (y_r, ẏ_r, ÿ_r):
#: z1 = q − y_r = (0.01, −0.005) and ẏ_r ≈ k1 z1, so s2⁰ starts near s2(0) = 0,
#: ṡ2 stays O(1) and the RBF input Z stays where S(Z) is far from 0 (Ŵ adapts).
SAMPLES = [((0.10 + 0.002 * k, -0.20 + 0.001 * k), (0.30 - 0.01 * k, 0.05 + 0.01 * k))
           for k in range(6)]
REFS = [((0.09 + 0.002 * k, -0.195 + 0.001 * k), (0.19 + 0.001 * k, -0.095 - 0.001 * k),
         (0.0, 0.0)) for k in range(6)]


def joint_state(k, q, qdot, names=("joint1", "joint2")):
    """The plant's sample k: stamped t_k = k · T_s."""
    msg = JointState()
    set_stamp(msg.header.stamp, k * T_S_NS)
    msg.name = list(names)
    msg.position = [float(v) for v in q]
    msg.velocity = [float(v) for v in qdot]
    return msg


def reference(first_k, refs, names=("joint1", "joint2")):
    """points[0] at header.stamp = first_k · T_s, then a preview T_s apart."""
    msg = JointTrajectory()
    msg.joint_names = list(names)
    set_stamp(msg.header.stamp, first_k * T_S_NS)
    for j, (y, yd, ydd) in enumerate(refs):
        p = JointTrajectoryPoint()
        p.positions, p.velocities, p.accelerations = list(y), list(yd), list(ydd)
        d = Duration()
        d.sec, d.nanosec = divmod(j * T_S_NS, 1_000_000_000)
        p.time_from_start = d
        msg.points.append(p)
    return msg


def swap(pair):
    return (pair[1], pair[0])


class Loop:
    """The probe wired to a controller."""

    def __init__(self, h, params=None):
        self.h = h
        params = {"expected_recorders": 1, "diagnostics_every": 1, **(params or {})}
        # with expected_recorders 1 the controller also waits for a reader of its
        # diagnostics; the second /effort_command reader stands in for the recorder
        self.efforts = h.subscribe(JointState, EFFORT_COMMAND)
        h.subscribe(JointState, EFFORT_COMMAND)
        self.diags = h.subscribe(JointState, DIAGNOSTICS)
        self.states = h.publisher(JointState, JOINT_STATES)
        self.refs = h.publisher(JointTrajectory, REFERENCE)
        self.ctrl = h.make(ControllerNode, params)
        self.law = Controller(core_config("controller", params))
        h.wait_matched(self.states)
        h.wait_matched(self.refs)

    def dropped_total(self):
        return sum(self.ctrl.dropped.values())

    def await_efforts(self, n):
        self.h.spin_until(lambda: len(self.efforts) >= n and len(self.diags) >= n,
                          f"{n} /effort_command and /controller/diagnostics messages")

    def feed_bad(self, msg, what):
        before = self.dropped_total()
        self.states.publish(msg)
        self.h.spin_until(lambda: self.dropped_total() > before, f"the controller to drop {what}")

    def expect(self, index, k):
        """Message ``index`` answers sample k: u and diagnostics of the core's step."""
        (q, qdot), (y, yd, _) = SAMPLES[k], REFS[k]
        u, diag = self.law.step(k * T_S_NS / 1e9, q, qdot, y, yd)
        effort, d = self.efforts[index], self.diags[index]
        assert stamp_to_ns(effort.header.stamp) == k * T_S_NS
        assert list(effort.name) == ["joint1", "joint2"]
        assert list(effort.effort) == list(u)                 # exact: the node is a shell
        assert stamp_to_ns(d.header.stamp) == k * T_S_NS
        assert tuple(d.name) == DIAGNOSTIC_LABELS
        assert list(d.position) == list(diag)
        return u, diag


def test_effort_and_diagnostics_equal_the_core_fed_the_same_samples(h):
    loop = Loop(h)
    loop.refs.publish(reference(0, REFS))
    for k, (q, qdot) in enumerate(SAMPLES):
        loop.states.publish(joint_state(k, q, qdot))
        loop.await_efforts(k + 1)
        u, diag = loop.expect(k, k)
    assert not loop.ctrl.dropped
    assert len(loop.efforts) == len(SAMPLES)
    assert all(math.isfinite(v) for v in u) and u != (0.0, 0.0)
    assert diag[DIAGNOSTIC_LABELS.index("W1_norm")] > 0.0      # the network adapted


def test_diagnostics_every_n_th_sample_carry_that_samples_signals(h):
    loop = Loop(h, {"diagnostics_every": 4})
    loop.refs.publish(reference(0, REFS))
    expected = []
    for k, (q, qdot) in enumerate(SAMPLES):
        loop.states.publish(joint_state(k, q, qdot))
        y, yd, _ = REFS[k]
        expected.append(loop.law.step(k * T_S_NS / 1e9, q, qdot, y, yd)[1])
        h.spin_until(lambda: len(loop.efforts) > k, f"/effort_command {k}")
    # 6 samples, every 4th: samples 0 and 4
    h.spin_until(lambda: len(loop.diags) >= 2, "2 diagnostics messages")
    assert [stamp_to_ns(d.header.stamp) for d in loop.diags] == [0, 4 * T_S_NS]
    assert [list(d.position) for d in loop.diags] == [list(expected[0]), list(expected[4])]


def test_reversed_joint_order_in_both_inputs_is_read_by_name(h):
    loop = Loop(h)
    loop.refs.publish(reference(0, [tuple(swap(v) for v in r) for r in REFS[:3]],
                                names=("joint2", "joint1")))
    for k in range(3):
        q, qdot = SAMPLES[k]
        loop.states.publish(joint_state(k, swap(q), swap(qdot), names=("joint2", "joint1")))
        loop.await_efforts(k + 1)
        loop.expect(k, k)


def test_reference_split_over_messages_and_preview_points(h):
    loop = Loop(h)
    loop.refs.publish(reference(0, REFS[:2]))        # steps 0, 1
    loop.refs.publish(reference(2, REFS[2:]))        # steps 2.. as a second chunk
    for k, (q, qdot) in enumerate(SAMPLES):
        loop.states.publish(joint_state(k, q, qdot))
    loop.await_efforts(len(SAMPLES))
    for k in range(len(SAMPLES)):
        loop.expect(k, k)


def test_a_sample_before_its_reference_waits_for_it(h):
    loop = Loop(h)
    q, qdot = SAMPLES[0]
    loop.states.publish(joint_state(0, q, qdot))
    h.spin_until(lambda: len(loop.ctrl.pending) == 1, "sample 0 queued in the controller")
    h.executor.spin_once(timeout_sec=0.05)
    assert loop.efforts == [] and loop.ctrl.steps == 0
    loop.refs.publish(reference(0, REFS[:1]))
    loop.await_efforts(1)
    loop.expect(0, 0)
    # a reference for other times does not answer a waiting sample
    q, qdot = SAMPLES[1]
    loop.states.publish(joint_state(1, q, qdot))
    loop.refs.publish(reference(2, REFS[2:3]))
    h.spin_until(lambda: len(loop.ctrl.pending) == 1 and loop.ctrl.reference,
                 "sample 1 queued and the t_2 reference stored")
    assert len(loop.efforts) == 1
    loop.refs.publish(reference(1, REFS[1:2]))
    loop.await_efforts(2)
    loop.expect(1, 1)


def test_bad_samples_are_dropped_counted_and_never_reach_the_law(h):
    loop = Loop(h)
    loop.refs.publish(reference(0, REFS))
    q0, qdot0 = SAMPLES[0]
    loop.states.publish(joint_state(0, q0, qdot0))
    loop.await_efforts(1)
    loop.expect(0, 0)

    q, qdot = SAMPLES[1]
    loop.feed_bad(joint_state(1, (math.nan, q[1]), qdot), "a NaN position")
    loop.feed_bad(joint_state(1, q, (qdot[0], -math.inf)), "an infinite velocity")
    loop.feed_bad(joint_state(1, q, ()), "a sample without velocity")
    loop.feed_bad(joint_state(1, q[:1], qdot), "a sample with one position")
    loop.feed_bad(joint_state(1, q, qdot, names=("shoulder", "elbow")), "unknown names")
    loop.feed_bad(joint_state(1, q, qdot, names=()), "a sample without names")
    loop.feed_bad(joint_state(0, q, qdot), "a repeated stamp")
    assert loop.ctrl.dropped == {
        "non-finite position or velocity": 2,
        "2 positions and 0 velocities, expected 2": 1,
        "1 positions and 2 velocities, expected 2": 1,
        "joint names ['shoulder', 'elbow']": 1,
        "joint names []": 1,
        "stamp 0 ns not after 0 ns": 1,
    }
    assert loop.ctrl.steps == 1 and len(loop.efforts) == 1

    # the next good sample's u is the core's fed only the good samples
    loop.states.publish(joint_state(1, q, qdot))
    loop.await_efforts(2)
    loop.expect(1, 1)
    # an older stamp after it is refused too
    loop.feed_bad(joint_state(0, q0, qdot0), "an older stamp")
    assert loop.ctrl.dropped["stamp 0 ns not after 200000 ns"] == 1
    q, qdot = SAMPLES[2]
    loop.states.publish(joint_state(2, q, qdot))
    loop.await_efforts(3)
    loop.expect(2, 2)
    assert len(loop.efforts) == 3


def test_nn_disabled_is_the_law_without_the_network(h):
    loop = Loop(h, {"nn.enabled": False})
    with_nn = Controller(core_config("controller", {}))
    loop.refs.publish(reference(0, REFS))
    for k, (q, qdot) in enumerate(SAMPLES):
        loop.states.publish(joint_state(k, q, qdot))
        loop.await_efforts(k + 1)
        u, diag = loop.expect(k, k)
        u_nn, _ = with_nn.step(k * T_S_NS / 1e9, q, qdot, REFS[k][0], REFS[k][1])
        assert diag[DIAGNOSTIC_LABELS.index("W1_norm")] == 0.0
        assert diag[DIAGNOSTIC_LABELS.index("W2_norm")] == 0.0
    assert u != u_nn        # once Ŵ has moved, the network changes u


def test_published_types_are_the_ones_loop_topics_declares(h):
    loop = Loop(h)

    def infos(topic):
        return [i for i in h.probe.get_publishers_info_by_topic(topic)
                if i.node_name == "controller"]

    # made once /joint_states and /reference have a publisher (the probe's)
    h.spin_until(lambda: infos(EFFORT_COMMAND) and infos(DIAGNOSTICS), "the publishers")
    for topic in (EFFORT_COMMAND, DIAGNOSTICS):
        assert [i.topic_type for i in infos(topic)] == [LOOP_TOPICS[topic]], topic
    assert loop.ctrl.NODE_NAME == "controller"


def test_inputs_in_other_valid_layouts_are_read_by_field(h):
    """frame_id set, effort filled, accelerations and effort in the reference points:
    the controller must read the same q, q̇, y_r, ẏ_r (rclpy serializes the probe's)."""
    loop = Loop(h)
    ref = reference(0, REFS[:3])
    ref.header.frame_id = "world"
    for p in ref.points:
        p.effort = [5.0, 5.0]
    loop.refs.publish(ref)
    for k in range(3):
        q, qdot = SAMPLES[k]
        msg = joint_state(k, q, qdot)
        msg.header.frame_id = "base" * (k + 1)
        msg.effort = [1.0, 2.0]
        loop.states.publish(msg)
        loop.await_efforts(k + 1)
        loop.expect(k, k)
    assert not loop.ctrl.dropped


def test_malformed_sample_bytes_are_dropped_and_never_reach_the_law(h):
    loop = Loop(h)
    loop.refs.publish(reference(0, REFS[:2]))
    q, qdot = SAMPLES[0]
    good = serialize_message(joint_state(0, q, qdot))
    loop.feed_bad(good[:-12], "a truncated sample")
    [(reason, count)] = loop.ctrl.dropped.items()
    assert count == 1 and "\n" not in reason, reason
    assert loop.ctrl.steps == 0
    loop.states.publish(good)
    loop.await_efforts(1)
    loop.expect(0, 0)


def test_a_sample_stamped_in_the_future_does_not_block_the_loop(h):
    """Another node's /joint_states far ahead waits at the back of the queue;
    the plant's samples after it are still answered in order (issue 13, item 5)."""
    loop = Loop(h)
    q, qdot = SAMPLES[0]
    future = joint_state(0, q, qdot)
    set_stamp(future.header.stamp, 10**18)
    loop.states.publish(future)
    h.spin_until(lambda: len(loop.ctrl.pending) == 1, "the future sample queued")
    loop.refs.publish(reference(0, REFS))
    for k in range(3):
        q, qdot = SAMPLES[k]
        loop.states.publish(joint_state(k, q, qdot))
        loop.await_efforts(k + 1)
        loop.expect(k, k)
    assert [s for s, _, _ in loop.ctrl.pending] == [10**18]
    assert not loop.ctrl.dropped
