"""The transport-delay core (issue 11): delays, loss, and "newest available at t_k".

Hand-derived values for each model, the generator against SplitMix64's
published first output, and the buffer against a brute-force reading of the
definition (the largest j with t_j + d_j ≤ t_k) on random delays.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delayed_arm_sim.core import transport_delay as td
from delayed_arm_sim.core.params import ParameterError, parameter_tree, transport_delay_configs

T_S = 200_000                                   # ns, the paper's 0.2 ms


def config(**section):
    tree = parameter_tree({"feedback_delay": {"ros__parameters": section}})
    return transport_delay_configs(tree)["feedback_delay"]


def test_splitmix64_first_output_of_seed_zero():
    # SplitMix64 seeded with 0: first output 0xE220A8397B1DCDAF (Vigna's reference code)
    assert int(td.splitmix64(np.uint64(0))) == 0xE220A8397B1DCDAF


def test_constant_delay_releases_at_stamp_plus_d():
    p, js, ls = td.parameter_vector(config(model="constant", delay=0.0006))
    for j, t in enumerate(range(0, 50 * T_S, T_S)):
        assert td.release_ns(p, js, ls, t, j) == t + 600_000


def test_constant_delay_of_three_samples_holds_the_sample_three_back():
    relay = td.TransportDelay(config(model="constant", delay=3 * T_S / 1e9), T_S, 1)
    held = [relay.sample(k * T_S, [float(k)])[0] for k in range(10)]
    # until t_3 the sample of t_0 (the initial value), then t_{k-3}
    assert held == [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    assert int(relay.state[td.STATE_HELD]) == 6           # the sample of t_6 is held


def test_initial_value_of_feedback_is_the_first_sample_of_commands_zero():
    feedback = td.TransportDelay(config(model="constant", delay=0.001), T_S, 2)
    assert list(feedback.sample(0, [5.0, -5.0])) == [5.0, -5.0]
    assert list(feedback.sample(T_S, [6.0, -6.0])) == [5.0, -5.0]
    tree = parameter_tree({"command_delay": {"ros__parameters": {
        "model": "constant", "delay": 0.001}}})
    command = td.TransportDelay(transport_delay_configs(tree)["command_delay"], T_S, 2)
    assert list(command.sample(0, [5.0, -5.0])) == [0.0, 0.0]


def test_zero_delay_is_the_message_itself():
    relay = td.TransportDelay(config(model="constant", delay=0.0), T_S, 3)
    rng = np.random.default_rng(1)
    for k in range(100):
        values = rng.normal(size=3)
        assert np.array_equal(relay.sample(k * T_S, values), values)


def test_sinusoid_is_clamped_to_zero_and_max():
    p, js, ls = td.parameter_vector(config(model="sinusoid", amplitude=0.002, frequency=2.0,
                                           phase=0.5, offset=0.0005, max=0.001))
    for t in np.linspace(0.0, 5.0, 101):
        raw = 0.0005 + 0.002 * math.sin(2.0 * t + 0.5)
        assert td.delay_seconds(p, js, t, 0) == min(max(raw, 0.0), 0.001)
    # t = 0: 0.0005 + 0.002 sin 0.5 = 0.00145885 > max
    assert td.delay_seconds(p, js, 0.0, 0) == 0.001


def test_jitter_is_uniform_in_range_and_reproducible_from_its_seed():
    c = config(model="jitter", jitter={"min": 0.0001, "max": 0.0005, "seed": 123})
    p, js, ls = td.parameter_vector(c)
    d = np.array([td.delay_seconds(p, js, j * 2e-4, j) for j in range(20_000)])
    assert d.min() >= 0.0001 and d.max() < 0.0005
    assert abs(d.mean() - 0.0003) < 0.0004 / math.sqrt(12) * 4 / math.sqrt(len(d))
    again = td.parameter_vector(config(model="jitter",
                                       jitter={"min": 0.0001, "max": 0.0005, "seed": 123}))
    assert all(td.delay_seconds(again[0], again[1], j * 2e-4, j) == d[j] for j in range(200))
    other = td.parameter_vector(config(model="jitter",
                                       jitter={"min": 0.0001, "max": 0.0005, "seed": 124}))
    assert sum(td.delay_seconds(other[0], other[1], j * 2e-4, j) == d[j]
               for j in range(200)) == 0


def test_jitter_reorders_and_newest_means_largest_stamp():
    # a later message overtaking an earlier one: j=0 arrives after j=1
    release = np.full(4, td.NEVER, dtype=np.int64)
    payload = np.zeros((4, 1))
    state = np.array([0, -1], dtype=np.int64)
    held = np.array([-1.0])
    td.push(release, payload, state, 500, np.array([0.0]))
    td.push(release, payload, state, 300, np.array([1.0]))
    assert td.newest_available(release, payload, state, 299, held) == -1
    assert td.newest_available(release, payload, state, 300, held) == 1
    assert held[0] == 1.0
    # j = 0 is available now but older than what is held: the hold stays on j = 1
    assert td.newest_available(release, payload, state, 600, held) == 1 and held[0] == 1.0


def test_loss_rate_and_lost_messages_are_never_delivered():
    c = config(model="constant", delay=0.0, loss={"probability": 0.25, "seed": 9})
    p, js, ls = td.parameter_vector(c)
    lost = np.array([td.is_lost(p, ls, j) for j in range(20_000)])
    assert abs(lost.mean() - 0.25) < 4 * math.sqrt(0.25 * 0.75 / len(lost))
    relay = td.TransportDelay(c, T_S, 1)
    last = 0.0                          # the sample of t_0 is held until one arrives
    for k in range(2000):
        held = relay.sample(k * T_S, [float(k)])[0]
        if not lost[k]:
            last = float(k)
        assert held == last             # never a lost one: the newest delivered before it


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 7), min_size=1, max_size=60),
       st.lists(st.booleans(), min_size=60, max_size=60))
def test_buffer_is_the_definition(delays, lost):
    """held at t_k = payload of max{j ≤ k : t_j + d_j ≤ t_k, not lost}, else initial."""
    capacity = max(delays) + 2
    release = np.full(capacity, td.NEVER, dtype=np.int64)
    payload = np.zeros((capacity, 1))
    state = np.array([0, -1], dtype=np.int64)
    held = np.array([-1.0])
    arrivals = []
    for k, d in enumerate(delays):
        at = td.NEVER if lost[k] else (k + d) * T_S
        arrivals.append(at)
        td.push(release, payload, state, at, np.array([float(k)]))
        td.newest_available(release, payload, state, k * T_S, held)
        available = [j for j in range(k + 1) if arrivals[j] <= k * T_S]
        assert held[0] == (max(available) if available else -1.0)


def test_bad_parameters_name_themselves():
    with pytest.raises(ParameterError, match=r"^feedback_delay\.model: must be 'none'"):
        config(model="gaussian")
    with pytest.raises(ParameterError, match=r"^feedback_delay\.jitter\.max: must be at least"):
        config(model="jitter", jitter={"min": 0.002, "max": 0.001, "seed": 0})
    with pytest.raises(ParameterError, match=r"^feedback_delay\.loss\.probability: must be >= 0 and <= 1"):
        config(model="constant", loss={"probability": 1.5, "seed": 0})
    with pytest.raises(ParameterError, match=r"^feedback_delay\.jitter\.seed: must be an integer"):
        config(model="jitter", jitter={"min": 0.0, "max": 0.001, "seed": -1})
    with pytest.raises(ParameterError, match=r"^feedback_delay\.delay: must be >= 0"):
        config(model="constant", delay=-0.001)


def test_model_none_switches_the_relay_off():
    assert transport_delay_configs(parameter_tree()) == {}
