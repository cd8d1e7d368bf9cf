"""docs/CONTROLLER_CONTRACT.md, kept by a controller written from that page alone.

``PD_CONTROLLER`` imports rclpy and the message packages, nothing of this
package.  It runs as its own process in place of ``controller``, with the
plant, the reference and the recorder started as ``ros2 run`` starts them;
the plant must finish its lockstep run, the PD node must end on the run's
end with status 0 and its answer on /run_end, and every recorded command
must be the PD law of the recorded sample and reference of its stamp.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

import experiment_helpers as eh
from test_by_hand import Terminals

pytestmark = pytest.mark.processes

KP, KD = 400.0, 40.0

PD_CONTROLLER = f"""
import sys
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

KP, KD = {KP}, {KD}
def qos(depth):
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
LOOP, END = qos(20000), qos(16)
ns = lambda t: t.sec * 10**9 + t.nanosec

rclpy.init()
node = rclpy.create_node("pd_controller")
reference, pending, sent = {{}}, [], [0]
state = {{"pub": None, "end": None}}

def on_reference(m):
    order = [m.joint_names.index(j) for j in ("joint1", "joint2")]
    for p in m.points:
        reference[ns(m.header.stamp) + ns(p.time_from_start)] = (
            [p.positions[i] for i in order], [p.velocities[i] for i in order], m.header.frame_id)
    answer()

def on_state(m):
    pending.append(m)
    answer()

def answer():
    pub = state["pub"]
    if pub is None or pub.get_subscription_count() < 1:
        return
    while pending and ns(pending[0].header.stamp) in reference:
        m = pending.pop(0)
        t = ns(m.header.stamp)
        y, yd, _ = reference.pop(t)
        order = [m.name.index(j) for j in ("joint1", "joint2")]
        q = [m.position[i] for i in order]
        v = [m.velocity[i] for i in order]
        out = JointState()
        out.header.stamp = m.header.stamp
        out.header.frame_id = m.header.frame_id
        out.name = ["joint1", "joint2"]
        out.effort = [KP * (y[j] - q[j]) + KD * (yd[j] - v[j]) for j in range(2)]
        pub.publish(out)
        sent[0] += 1

states = node.create_subscription(JointState, "/joint_states", on_state, LOOP)
references = node.create_subscription(JointTrajectory, "/reference", on_reference, LOOP)
end_pub = node.create_publisher(DiagnosticStatus, "/run_end", END)

def on_end(m):
    if m.name == "plant" and state["end"] is None:
        state["end"] = m
        end_pub.publish(DiagnosticStatus(
            level=DiagnosticStatus.OK, name="pd_controller", hardware_id=m.hardware_id,
            values=[KeyValue(key="/effort_command", value=str(sent[0]))]))
node.create_subscription(DiagnosticStatus, "/run_end", on_end, END)

def start():
    if state["pub"] is None and states.get_publisher_count() and references.get_publisher_count():
        state["pub"] = node.create_publisher(JointState, "/effort_command", LOOP)
    answer()
node.create_timer(0.01, start)
print("pd_controller ready", flush=True)
while state["end"] is None:
    rclpy.spin_once(node, timeout_sec=0.1)
end_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
print(f"pd_controller: end; published {{sent[0]}} /effort_command", flush=True)
sys.exit(0 if state["end"].level == DiagnosticStatus.OK else 1)
"""


def test_a_pd_controller_from_the_contract_alone_runs_the_plant_in_lockstep(tmp_path):
    config = str(eh.REPO / "config" / "paper.yaml")
    ros = ["--ros-args", "--params-file", config]
    terminals = Terminals(tmp_path)
    try:
        terminals.start("pd", [sys.executable, "-c", PD_CONTROLLER])
        eh.wait_for(lambda: "ready" in terminals.text("pd"), "the PD controller",
                    terminals.procs["pd"], timeout=60)
        terminals.start_node(["recorder", *ros, "-p", f"output:={tmp_path / 'bag'}",
                              "-p", f"config_file:={config}", "-p",
                              "topics:=[/joint_states, /reference, /effort_command]"])
        terminals.start_node(["plant", *ros, "-p", "duration:=0.1"])
        terminals.start_node(["reference", *ros])
        for name in ("plant", "reference", "pd", "recorder"):
            assert terminals.wait_end(name, 120) == 0, terminals.text(name)
    finally:
        terminals.close()
    assert "finished: 500 steps" in terminals.text("plant")
    assert "published 500 /effort_command" in terminals.text("pd")
    assert "; complete" in terminals.text("recorder")   # it heard the PD node's count
    bag = eh.read_with_rosbags(tmp_path / "bag")
    states = {eh.stamp_ns(m): m for _, m in bag["/joint_states"][1]}
    reference = {}
    for _, m in bag["/reference"][1]:
        for p in m.points:
            t = eh.stamp_ns(m) + p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
            reference[t] = (p.positions, p.velocities)
    commands = [m for _, m in bag["/effort_command"][1]]
    assert [eh.stamp_ns(m) for m in commands] == [k * eh.T_S_NS for k in range(500)]
    for m in commands:
        s = states[eh.stamp_ns(m)]
        y, yd = reference[eh.stamp_ns(m)]
        u = KP * (np.asarray(y) - s.position) + KD * (np.asarray(yd) - s.velocity)
        assert list(m.effort) == list(u)
    # the plant stepped on them: the held torque of sample k + 1 is u_k
    assert list(states[eh.T_S_NS].effort) == list(commands[0].effort)

