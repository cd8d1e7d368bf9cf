"""The ``plant`` node in-process on real rclpy/DDS.

A probe node plays the controller: it publishes ``/effort_command`` and
subscribes to ``/joint_states`` and ``/clock``.  The physics is checked
elsewhere against hand-worked values; here the node must be an exact shell
over ``PlantSimulator``: same commands in, bit-identical states out.
"""

from __future__ import annotations

import math

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delayed_arm_sim.core.simulator import PlantSimulator
from delayed_arm_sim.nodes.plant_node import PlantNode
from delayed_arm_sim.interface.topics import (
    CLOCK,
    EFFORT_COMMAND,
    JOINT_STATES,
    stamp_to_ns,
)

from ros_node_helpers import core_config, set_stamp

pytestmark = pytest.mark.ros

T_S_NS = 200_000                       # the default control_period, 0.2 ms


def command(stamp_ns, effort, names=("joint1", "joint2")):
    msg = JointState()
    set_stamp(msg.header.stamp, stamp_ns)
    msg.name = list(names)
    msg.effort = [float(e) for e in effort]
    return msg


class Loop:
    """The probe wired to a plant: samples, clocks, and a command publisher."""

    def __init__(self, h, params=None, extra_state_readers=0):
        self.h = h
        self.states = h.subscribe(JointState, JOINT_STATES)
        for _ in range(extra_state_readers):    # stand-ins for a recorder
            h.subscribe(JointState, JOINT_STATES)
        self.clocks = h.subscribe(Clock, CLOCK)
        self.cmd = h.publisher(JointState, EFFORT_COMMAND)
        self.plant = h.make(PlantNode, params)
        h.spin_until(lambda: self.states, "sample 0 on /joint_states")
        h.wait_matched(self.cmd)

    def send(self, stamp_ns, effort, names=("joint1", "joint2")):
        self.cmd.publish(command(stamp_ns, effort, names))

    def dropped_total(self):
        return sum(self.plant.dropped.values())

    def send_and_await_drop(self, stamp_ns, effort, names=("joint1", "joint2")):
        before = self.dropped_total()
        self.send(stamp_ns, effort, names)
        self.h.spin_until(lambda: self.dropped_total() > before,
                          f"the plant to drop the command {list(names)} {effort} "
                          f"stamped {stamp_ns} ns")

    def step(self, effort, names=("joint1", "joint2")):
        """Answer the newest sample with ``effort``; return the next sample."""
        n = len(self.states)
        self.send(stamp_to_ns(self.states[-1].header.stamp), effort, names)
        self.h.spin_until(lambda: len(self.states) > n, f"sample {n} on /joint_states")
        return self.states[-1]


def test_sample_zero_is_the_initial_state_with_zero_effort(h):
    loop = Loop(h, {"initial_position": [0.3, -0.2], "initial_velocity": [0.1, -0.05]})
    s0 = loop.states[0]
    assert stamp_to_ns(s0.header.stamp) == 0
    assert list(s0.name) == ["joint1", "joint2"]
    assert list(s0.position) == [0.3, -0.2]
    assert list(s0.velocity) == [0.1, -0.05]
    assert list(s0.effort) == [0.0, 0.0]


def test_steps_only_on_the_command_stamped_with_the_awaited_sample(h):
    loop = Loop(h)
    for wrong in (T_S_NS, 1, 10 * T_S_NS):          # not t_0 = 0
        loop.send_and_await_drop(wrong, (1.0, 2.0))
    assert loop.plant.sim.k == 0
    assert len(loop.states) == 1
    assert loop.plant.dropped == {f"stamp {w} ns, awaiting 0 ns": 1
                                  for w in (T_S_NS, 1, 10 * T_S_NS)}

    s1 = loop.step((1.0, 2.0))                        # stamped 0: the one awaited
    assert stamp_to_ns(s1.header.stamp) == T_S_NS
    assert list(s1.effort) == [1.0, 2.0]
    # the answer to sample 0 again is now stale: dropped, no step
    loop.send_and_await_drop(0, (5.0, 5.0))
    assert loop.plant.dropped["stamp 0 ns, awaiting 200000 ns"] == 1
    s2 = loop.step((-3.0, 0.5))
    assert stamp_to_ns(s2.header.stamp) == 2 * T_S_NS
    assert list(s2.effort) == [-3.0, 0.5]
    assert [stamp_to_ns(s.header.stamp) for s in loop.states] == [0, T_S_NS, 2 * T_S_NS]


def test_bad_commands_are_dropped_counted_by_reason_and_the_plant_runs_on(h):
    loop = Loop(h)
    bad = [
        ((1.0, 2.0, 3.0), ("joint1", "joint2", "joint3")),
        ((1.0,), ("joint1",)),
        ((), ()),
        ((1.0, 2.0), ("shoulder", "elbow")),
        ((1.0, 2.0), ("joint1", "joint1")),
    ]
    for effort, names in bad:                        # each stamped t_0: only its content is bad
        loop.send_and_await_drop(0, effort, names)
    assert loop.plant.sim.k == 0 and len(loop.states) == 1
    assert loop.plant.dropped == {
        "3 efforts, expected 2": 1,
        "1 efforts, expected 2": 1,
        "0 efforts, expected 2": 1,
        "unknown joint names ['shoulder', 'elbow']": 1,
        "unknown joint names ['joint1', 'joint1']": 1,
    }
    # still running: good commands step it, names in either order
    s1 = loop.step((1.5, -2.5))
    assert stamp_to_ns(s1.header.stamp) == T_S_NS and list(s1.effort) == [1.5, -2.5]
    s2 = loop.step((7.0, 4.0), names=("joint2", "joint1"))   # u2 = 7, u1 = 4
    assert stamp_to_ns(s2.header.stamp) == 2 * T_S_NS and list(s2.effort) == [4.0, 7.0]
    assert sum(loop.plant.dropped.values()) == 5


@pytest.mark.parametrize("effort", [(math.nan, 1.0), (1.0, math.inf), (-math.inf, 0.0)])
def test_a_non_finite_awaited_command_is_divergence_not_bad_input(h, effort):
    """The command the loop waits for, not finite: the law diverged."""
    loop = Loop(h)
    loop.step((1.0, 2.0))
    loop.send(T_S_NS, effort)
    h.spin_until(lambda: loop.plant.done, "the plant to stop")
    assert loop.plant.exit_code == 1
    assert "diverged at t = 0.0002 s" in loop.plant.error
    assert "not finite" in loop.plant.error
    assert loop.plant.sim.k == 1 and len(loop.states) == 2
    assert not loop.plant.dropped


def test_node_state_equals_the_core_stepped_with_the_same_commands(h):
    params = {"initial_position": [0.4, -0.3], "initial_velocity": [0.2, 0.1],
              "disturbance.offset": [0.7, -0.2]}
    loop = Loop(h, params)
    sim = PlantSimulator(core_config("plant", params))
    commands = [(3.0, -1.0), (2.5, 0.25), (-4.0, 6.0), (0.0, 0.0), (10.0, -10.0), (1e-3, 2.0)]
    for k, u in enumerate(commands, start=1):
        sample = loop.step(u)
        q1, q2, v1, v2 = sim.step(*u)
        assert stamp_to_ns(sample.header.stamp) == k * T_S_NS == sim.t_ns
        assert list(sample.position) == [q1, q2]            # exact: the node is a shell
        assert list(sample.velocity) == [v1, v2]
        assert list(sample.effort) == list(u) == list(sim.effort)
    assert sample.position[0] != 0.4                   # it did move


def test_clock_every_fifth_sample_at_1khz_with_0_2ms_period(h):
    # the plant waits for its /clock reader (clock_readers, default 1), so none is lost
    loop = Loop(h, {"clock_rate": 1000.0})
    for _ in range(12):
        loop.step((0.5, 0.5))
    assert stamp_to_ns(loop.states[-1].header.stamp) == 12 * T_S_NS
    h.spin_until(lambda: len(loop.clocks) >= 3, "3 /clock messages")
    assert [stamp_to_ns(c.clock) for c in loop.clocks] == [0, 1_000_000, 2_000_000]


def test_clock_rate_of_one_per_sample(h):
    loop = Loop(h, {"clock_rate": 5000.0})
    for _ in range(4):
        loop.step((0.0, 0.0))
    h.spin_until(lambda: len(loop.clocks) >= 5, "5 /clock messages")
    assert [stamp_to_ns(c.clock) for c in loop.clocks] == [k * T_S_NS for k in range(5)]


def test_duration_stops_cleanly_after_exactly_duration_over_period_steps(h):
    loop = Loop(h, {"duration": 0.002})           # 0.002 s / 0.2 ms = 10 steps
    plant = loop.plant
    assert not plant.done
    for k in range(10):
        n = len(loop.states)
        loop.send(stamp_to_ns(loop.states[-1].header.stamp), (0.1 * k, -0.1 * k))
        if k < 9:
            h.spin_until(lambda: len(loop.states) > n, f"sample {n}")
    h.spin_until(lambda: plant.done, "the plant to finish")
    assert plant.exit_code == 0
    assert plant.sim.k == 10
    assert plant.sim.t_ns == 2_000_000
    # samples t_0 .. t_9 were each answered; the run ends at t_10 = duration
    assert [stamp_to_ns(s.header.stamp) for s in loop.states] == [k * T_S_NS for k in range(10)]
    # done means done: a command for t_10 steps nothing
    loop.send_and_await_drop(10 * T_S_NS, (1.0, 1.0))
    assert plant.sim.k == 10 and len(loop.states) == 10


def test_divergence_stops_with_exit_code_1_and_one_line_error(h, capfd):
    loop = Loop(h)
    for _ in range(3):
        loop.step((1.0, -1.0))
    published = [(stamp_to_ns(s.header.stamp), list(s.position)) for s in loop.states]
    loop.send(3 * T_S_NS, (1e9, 1e9))
    h.spin_until(lambda: loop.plant.done, "the divergence guard to stop the plant")
    assert loop.plant.exit_code == 1
    # what was published stays published, nothing diverged went out after it
    h.executor.spin_once(timeout_sec=0.05)
    assert [(stamp_to_ns(s.header.stamp), list(s.position)) for s in loop.states] == published
    assert all(math.isfinite(v) for s in loop.states for v in (*s.position, *s.velocity))
    err = capfd.readouterr().err
    errors = [line for line in err.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1, err
    assert "[plant]: plant diverged at t = 0.0008 s" in errors[0]
    assert "max_speed 500.0" in errors[0]


def test_command_timeout_warns_then_stops_with_exit_code_1(h, capfd):
    # the watchdog looks every command_timeout / 2 = 0.1 s: a warning window
    # [0.2 s, 2.0 s) of many looks, even on a loaded machine
    loop = Loop(h, {"command_timeout": 0.2, "command_timeout_limit": 2.0})
    h.spin_until(lambda: loop.plant.done, "the command timeout limit to stop the plant")
    err = capfd.readouterr().err
    assert loop.plant.exit_code == 1, err
    assert loop.plant.sim.k == 0 and len(loop.states) == 1      # never stepped on its own
    warnings = [line for line in err.splitlines() if "[WARN]" in line]
    errors = [line for line in err.splitlines() if "[ERROR]" in line]
    assert len(warnings) >= 1, err
    assert all("[plant]: waiting" in w and "t = 0.0000 s" in w for w in warnings), err
    assert len(errors) == 1 and "command_timeout_limit 2.0 s" in errors[0], err
    assert err.index(warnings[0]) < err.index(errors[0]), err


def test_free_running_steps_on_its_timer_and_holds_the_latest_command(h):
    loop = Loop(h, {"lockstep": False})
    plant = loop.plant
    # no command yet: it steps anyway, with zero effort
    h.spin_until(lambda: len(loop.states) >= 5, "5 free-running samples")
    assert all(list(s.effort) == [0.0, 0.0] for s in loop.states[:5])
    # any stamp is taken in free-running mode; the newest command is held
    loop.send(123_456_789, (1.0, -2.0))
    h.spin_until(lambda: list(loop.states[-1].effort) == [1.0, -2.0], "the command held")
    first = len(loop.states) - 1
    h.spin_until(lambda: len(loop.states) >= first + 5, "5 more samples")
    assert all(list(s.effort) == [1.0, -2.0] for s in loop.states[first:])
    loop.send(0, (3.0, 4.0), names=("joint2", "joint1"))
    h.spin_until(lambda: list(loop.states[-1].effort) == [4.0, 3.0], "the newer command held")
    stamps = [stamp_to_ns(s.header.stamp) for s in loop.states]
    assert stamps == [k * T_S_NS for k in range(len(stamps))]
    assert not plant.dropped
    # bad commands are still refused
    loop.send(0, (math.nan, 1.0))
    h.spin_until(lambda: plant.dropped["non-finite effort"] == 1, "the NaN command dropped")
    n = len(loop.states)
    h.spin_until(lambda: len(loop.states) >= n + 3, "3 more samples")
    assert list(loop.states[-1].effort) == [4.0, 3.0]


def test_commands_in_other_valid_layouts_are_read_by_field(h):
    """A controller from elsewhere may fill frame_id, position and velocity: the
    plant must still read the effort (the probe serializes with rclpy's own CDR)."""
    loop = Loop(h)
    msg = command(0, (2.0, -1.0))
    msg.header.frame_id = "base"                   # odd length: shifts the alignment
    msg.position = [9.0, 9.0]
    msg.velocity = [8.0, 8.0]
    loop.cmd.publish(msg)
    h.spin_until(lambda: len(loop.states) == 2, "sample 1")
    assert list(loop.states[1].effort) == [2.0, -1.0]
    msg = command(T_S_NS, (3.0, 4.0), names=("joint2", "joint1"))
    msg.header.frame_id = "a_longer_frame_name"
    msg.position = [1.0, 2.0]
    loop.cmd.publish(msg)
    h.spin_until(lambda: len(loop.states) == 3, "sample 2")
    assert list(loop.states[2].effort) == [4.0, 3.0]
    assert not loop.plant.dropped


def test_malformed_command_bytes_are_dropped_and_the_plant_runs_on(h):
    loop = Loop(h)
    good = serialize_message(command(0, (1.0, 2.0)))
    before = loop.dropped_total()
    loop.cmd.publish(good[:-9])                        # truncated inside the efforts
    h.spin_until(lambda: loop.dropped_total() > before, "the truncated command dropped")
    assert loop.plant.sim.k == 0 and len(loop.states) == 1
    [(reason, count)] = loop.plant.dropped.items()
    assert count == 1 and "\n" not in reason, reason
    loop.cmd.publish(good)
    h.spin_until(lambda: len(loop.states) == 2, "sample 1 after the malformed command")
    assert list(loop.states[1].effort) == [1.0, 2.0]


def test_effort_limit_clamps_the_held_torque_per_joint(h):
    params = {"effort_limit": [1.0, 0.0]}             # joint 2: 0 = no limit
    loop = Loop(h, params)
    sim = PlantSimulator(core_config("plant", params))
    for u, held in (((5.0, -7.0), [1.0, -7.0]), ((-3.0, 20.0), [-1.0, 20.0]),
                    ((0.5, 0.0), [0.5, 0.0])):
        sample = loop.step(u)
        q1, q2, v1, v2 = sim.step(*u)
        assert list(sample.effort) == held
        assert list(sample.position) == [q1, q2] and list(sample.velocity) == [v1, v2]


def test_a_flood_of_foreign_commands_does_not_push_out_the_awaited_one(h):
    """10,000 commands at other stamps right after the real one, all queued
    before the plant runs: the real one is still taken."""
    loop = Loop(h)
    flood = h.publisher(JointState, EFFORT_COMMAND)
    h.wait_matched(flood)
    loop.send(0, (1.0, 2.0))                           # the awaited command, first
    junk = serialize_message(command(7 * T_S_NS, (9.0, 9.0)))
    for _ in range(10_000):                            # nothing spins meanwhile
        flood.publish(junk)
    h.spin_until(lambda: len(loop.states) >= 2, "sample 1 after the flood", timeout=20)
    assert list(loop.states[1].effort) == [1.0, 2.0]
    h.spin_until(lambda: loop.dropped_total() > 0, "the flood dropped")
    assert set(loop.plant.dropped) == {f"stamp {7 * T_S_NS} ns, awaiting {T_S_NS} ns"}
