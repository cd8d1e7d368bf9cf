"""The relay node ``delay`` over real DDS.

A probe plays the upstream node, publishing samples stamped t_k = k T_s, and
reads the relay's output: every output is stamped t_k and carries the sample
of the newest input available at t_k in simulated time.
"""

from __future__ import annotations

import pytest
from sensor_msgs.msg import JointState

from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim.core import transport_delay as td
from delayed_arm_sim.nodes.delay_node import DelayNode
from delayed_arm_sim.interface.topics import (
    COMMAND_DELAYED,
    EFFORT_COMMAND,
    FEEDBACK_DELAYED,
    JOINT_NAMES,
    JOINT_STATES,
    stamp_to_ns,
)
from ros_node_helpers import core_config, overrides, set_stamp

pytestmark = pytest.mark.ros

T_S = 200_000
N = 40


def _relay(h, name, params):
    node = DelayNode(name, context=h.context, parameter_overrides=overrides(params))
    return h.add(node)


def _feed(h, topic, out_topic, messages):
    received = h.subscribe(JointState, out_topic)
    pub = h.publisher(JointState, topic)
    h.wait_matched(pub)
    for m in messages:
        pub.publish(m)
    h.spin_until(lambda: len(received) >= len(messages), f"{len(messages)} relayed messages")
    return received


def _state(k):
    m = JointState()
    set_stamp(m.header.stamp, k * T_S)
    m.name = list(JOINT_NAMES)
    m.position = [0.1 * k, -0.1 * k]
    m.velocity = [float(k), -float(k)]
    m.effort = [10.0 + k, -10.0 - k]
    return m


def test_feedback_sample_arrives_d_later_in_simulated_time(h):
    # d = 3 samples: the output stamped t_k carries the sample of t_{k-3}
    _relay(h, "feedback_delay", {"model": "constant", "delay": 0.0006})
    out = _feed(h, JOINT_STATES, FEEDBACK_DELAYED, [_state(k) for k in range(N)])
    assert [stamp_to_ns(m.header.stamp) for m in out] == [k * T_S for k in range(N)]
    for k, m in enumerate(out):
        source = max(k - 3, 0)          # until t_3: the sample of t_0
        assert list(m.position) == [0.1 * source, -0.1 * source]
        assert list(m.velocity) == [float(source), -float(source)]
        assert list(m.effort) == [10.0 + source, -10.0 - source]


def test_jitter_and_loss_as_the_core_computes_from_the_seed(h):
    params = {"model": "jitter", "jitter.min": 0.0, "jitter.max": 0.001, "jitter.seed": 5,
              "loss.probability": 0.2, "loss.seed": 11}
    _relay(h, "feedback_delay", params)
    out = _feed(h, JOINT_STATES, FEEDBACK_DELAYED, [_state(k) for k in range(N)])
    # the definition, with the core only for its draws: at t_k the newest sample
    # whose release time has come (lost ones never come), else the sample of t_0
    p, jitter_seed, loss_seed = td.parameter_vector(core_config("feedback_delay", params))
    release = [td.release_ns(p, jitter_seed, loss_seed, j * T_S, j) for j in range(N)]
    expected = []
    for k in range(N):
        arrived = [j for j in range(k + 1) if release[j] <= k * T_S]
        expected.append(0.1 * max(arrived) if arrived else 0.0)
    assert [m.position[0] for m in out] == pytest.approx(expected, abs=0)
    # the draws did something: some samples held back, not just the identity
    assert expected != [0.1 * k for k in range(N)]


def test_command_relay_holds_zero_torque_until_the_first_command(h):
    _relay(h, "command_delay", {"model": "constant", "delay": 0.0004})
    commands = []
    for k in range(10):
        m = JointState()
        set_stamp(m.header.stamp, k * T_S)
        m.name = list(JOINT_NAMES)
        m.effort = [float(k + 1), -float(k + 1)]
        commands.append(m)
    out = _feed(h, EFFORT_COMMAND, COMMAND_DELAYED, commands)
    assert [list(m.effort) for m in out] == (
        [[0.0, 0.0]] * 2 + [[float(k - 1), -float(k - 1)] for k in range(2, 10)])
    assert all(len(m.position) == 0 and len(m.velocity) == 0 for m in out)


def test_a_node_of_another_name_is_refused(h):
    with pytest.raises(ParameterError, match="node name 'delay': must be one of"):
        DelayNode(context=h.context)
