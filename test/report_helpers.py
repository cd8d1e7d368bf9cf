"""A small hand-made run for the report tests: messages, a Recording, a bag.

The run (T_s = 0.5 s, six lockstep steps k = 0..5 at t_k = 0.5 k s):

    k   t_k   y_r(t_k)          q(t_k) − y_r(t_k)   ‖q − y_r‖   u_k
    0   0.0   ( 0.0,  1.5)      ( 10,  0)           10          (−900,  10)
    1   0.5   ( 0.5,  1.0)      ( 0,  −8)            8          (  50, −60)
    2   1.0   ( 1.0,  0.5)      ( 6,   0)            6          (   3,  −4)
    3   1.5   ( 1.5,  0.0)      ( 0.3, 0.4)          0.5        (  −7,   2)
    4   2.0   ( 1.0, −0.5)      ( 0.0, 0.1)          0.1        (   5,   1)
    5   2.5   ( 0.5, −1.0)      ( 0.6, −0.8)         1.0        ( 0.5, −6.5)

Second half: t_end = 2.5, t_k ≥ 1.25 → k = 3, 4, 5.
  rms = sqrt((0.5² + 0.1² + 1.0²) / 3) = sqrt(1.26 / 3) = sqrt(0.42)
  max = 1.0
  per joint 1: |0.3|, |0.0|, |0.6| → rms sqrt((0.09 + 0 + 0.36)/3) = sqrt(0.15), max 0.6
  per joint 2: |0.4|, |0.1|, |0.8| → rms sqrt((0.16 + 0.01 + 0.64)/3) = sqrt(0.27), max 0.8
max |u| = 900; after 1 s (k = 2..5): max(3, 4, 7, 2, 5, 1, 0.5, 6.5) = 7
steps = 6; sim_duration = 2.5 + 0.5 − 0 = 3.0 s; wall_time 1.5 s → real_time_factor 2.0

The reference comes as two /reference messages: stamp 0 s with points at
+0, +0.5, +1.0 s and a preview at +1.5 s holding a wrong value (99, 99) that
must lose to the second message's points[0]; stamp 1.5 s with points at +0,
+0.5, +1.0 s.  ẏ_r = 10 y_r and ÿ_r = 100 y_r, so each field is told apart.
Diagnostics (stamped JointState): W1_norm = 0.1 k, W2_norm = 0.2 k, Y = 1.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

T_S_NS = 500_000_000
STEPS = 6
Y_R = [(0.0, 1.5), (0.5, 1.0), (1.0, 0.5), (1.5, 0.0), (1.0, -0.5), (0.5, -1.0)]
D = [(10.0, 0.0), (0.0, -8.0), (6.0, 0.0), (0.3, 0.4), (0.0, 0.1), (0.6, -0.8)]
U = [(-900.0, 10.0), (50.0, -60.0), (3.0, -4.0), (-7.0, 2.0), (5.0, 1.0), (0.5, -6.5)]
QDOT = [(0.1 * k, -0.1 * k) for k in range(STEPS)]
HELD = [(0.0, 0.0)] + U[:-1]          # the torque held when sample k was taken
WALL_TIME = 1.5
LABELS = ["W1_norm", "W2_norm", "Y"]

EXPECTED = {
    "rms_tracking_error": math.sqrt(0.42),
    "max_tracking_error": 1.0,
    "rms_tracking_error_joint1": math.sqrt(0.15),
    "max_tracking_error_joint1": 0.6,
    "rms_tracking_error_joint2": math.sqrt(0.27),
    "max_tracking_error_joint2": 0.8,
    "max_abs_effort": 900.0,
    "max_abs_effort_after_1s": 7.0,
    "steps": 6,
    "sim_duration": 3.0,
    "wall_time": 1.5,
    "real_time_factor": 2.0,
    "control_period": 0.5,
    "tracking_samples": 3,
    "final_W1_norm": 0.5,
    "final_W2_norm": 1.0,
}


def q_at(k):
    return tuple(Y_R[k][j] + D[k][j] for j in range(2))


class Message(NamedTuple):       # the shape of delayed_arm_sim.bag.reader.BagMessage
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


def _stamp(msg, t_ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)


def joint_state(t_ns, position=(), velocity=(), effort=(), names=("joint1", "joint2")):
    from sensor_msgs.msg import JointState

    m = JointState()
    _stamp(m, t_ns)
    m.name = list(names)
    m.position, m.velocity, m.effort = list(position), list(velocity), list(effort)
    return m


def trajectory(t_ns, points):
    """points: (time_from_start_ns, y_r pair)"""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    m = JointTrajectory()
    _stamp(m, t_ns)
    m.joint_names = ["joint1", "joint2"]
    for tfs, y in points:
        p = JointTrajectoryPoint()
        p.positions = list(y)
        p.velocities = [10 * v for v in y]
        p.accelerations = [100 * v for v in y]
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(tfs, 1_000_000_000)
        m.points.append(p)
    return m


def run_messages(*, clock=True):
    """The hand-made run as (topic, type name, message, log time) in log-time order."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    js, traj, clk = ("sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory",
                     "rosgraph_msgs/msg/Clock")
    out = []
    for k in range(STEPS):
        t = k * T_S_NS
        if clock:
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(t, 1_000_000_000)
            out.append(("/clock", clk, c, t))
        if k == 0:
            points = [(i * T_S_NS, Y_R[i]) for i in range(3)] + [(3 * T_S_NS, (99.0, 99.0))]
            out.append(("/reference", traj, trajectory(t, points), t))
        if k == 3:
            points = [(i * T_S_NS, Y_R[3 + i]) for i in range(3)]
            out.append(("/reference", traj, trajectory(t, points), t))
        out.append(("/joint_states", js, joint_state(t, q_at(k), QDOT[k], HELD[k]), t))
        out.append(("/effort_command", js, joint_state(t, effort=U[k]), t))
        d = JointState()
        _stamp(d, t)
        d.name = LABELS
        d.position = [0.1 * k, 0.2 * k, 1.0]
        out.append(("/controller/diagnostics", js, d, t))
    return out


def bag_messages(**kwargs):
    """The run as BagMessage-shaped tuples of real CDR bytes."""
    from rclpy.serialization import serialize_message

    return [Message(topic, type_name, t, serialize_message(m))
            for topic, type_name, m, t in run_messages(**kwargs)]


def write_bag(bag_dir, *, skip_topics=(), wall_time=WALL_TIME, chunk_size=None):
    """The run as a rosbag2 bag written by delayed_arm_sim.bag.BagWriter."""
    from rclpy.serialization import serialize_message

    from delayed_arm_sim.bag import RUN_METADATA, BagWriter

    kwargs = {} if chunk_size is None else {"chunk_size": chunk_size}
    writer = BagWriter(bag_dir, **kwargs)
    added = set()
    for topic, type_name, m, t in run_messages():
        if topic in skip_topics:
            continue
        if topic not in added:
            writer.add_topic(topic, type_name)
            added.add(topic)
        writer.write(topic, bytes(serialize_message(m)), t)
    if wall_time is not None:
        writer.add_metadata(RUN_METADATA, {"wall_time": repr(wall_time)})
    writer.close()
    return writer.mcap_path


def recording(**overrides):
    """The run as a Recording built straight from the table (no CDR)."""
    from delayed_arm_sim.report.recording import Recording

    t_ns = np.arange(STEPS, dtype=np.int64) * T_S_NS
    y_r = np.array(Y_R)
    fields = dict(
        t_ns=t_ns, t=t_ns / 1e9, q=np.array([q_at(k) for k in range(STEPS)]),
        qdot=np.array(QDOT), effort_held=np.array(HELD),
        t_u_ns=t_ns.copy(), t_u=t_ns / 1e9, u=np.array(U),
        t_ref_ns=t_ns.copy(), t_ref=t_ns / 1e9, ref_pos=y_r, ref_vel=10 * y_r,
        ref_acc=100 * y_r, y_r=y_r.copy(), y_r_dot=10 * y_r, y_r_ddot=100 * y_r,
        t_diag_ns=t_ns.copy(), t_diag=t_ns / 1e9,
        diagnostics={"W1_norm": 0.1 * np.arange(STEPS), "W2_norm": 0.2 * np.arange(STEPS),
                     "Y": np.ones(STEPS)},
        wall_time=WALL_TIME,
        topic_counts={"/joint_states": STEPS, "/effort_command": STEPS},
    )
    fields.update(overrides)
    return Recording(**fields)


class Synthetic:
    """Arrays shaped like a ``SimulationResult`` of ``steps`` samples (sines and
    cosines), for ``write_headless_bag``."""

    def __init__(self, steps: int, period_ns: int, diagnostics_every: int, labels: tuple):
        self.t_ns = np.arange(steps, dtype=np.int64) * period_ns
        t = self.t_ns / 1e9
        wave = np.stack([np.sin(t), np.cos(t)], axis=1)
        self.q = self.qdot = self.effort_held = self.u = wave
        self.y_r, self.y_r_dot, self.y_r_ddot = 1.5 * wave, -wave, -1.5 * wave
        self.diagnostics_t_ns = self.t_ns[::diagnostics_every]
        self.diagnostics = np.repeat(wave[::diagnostics_every, :1], len(labels), axis=1)
        self.diagnostic_labels = labels
        self.steps = steps
        self.error = None
        self.diverged_at = None
        self.control_period_ns = period_ns
