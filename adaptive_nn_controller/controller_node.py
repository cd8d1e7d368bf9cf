"""Node ``controller``: the adaptive NN law between ``/joint_states`` and ``/effort_command``.

For each ``/joint_states`` sample t_k it takes the ``/reference`` sample of the
same time, runs the law ``controller.law`` names (``law.AdaptiveNNController``,
the paper's, or a baseline of ``baselines``) and publishes u_k on
``/effort_command`` stamped t_k, and the internal signals on
``/controller/diagnostics`` (on every ``diagnostics_every``-th sample): a
``sensor_msgs/JointState`` stamped t_k whose
``name`` lists the signal labels (``law.DIAGNOSTIC_LABELS``) and whose
``position`` holds their values.  A sample whose reference has not arrived yet
waits for it.  Bad samples are dropped, counted, and warned about.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque

from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from adaptive_nn_controller.baselines import make_law
from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.ros import wire
from delayed_arm_sim.ros.cdr import JointStateEncoder, JointStateReader, JointTrajectoryReader
from delayed_arm_sim.ros.gate import SubscriberGate
from delayed_arm_sim.ros.interfaces import (
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    REFERENCE,
    loop_qos,
)
from delayed_arm_sim.ros.executor import steady_timer
from delayed_arm_sim.ros.main import run_node
from delayed_arm_sim.ros.parameters import declare_and_check

_ORDERS = {JOINT_NAMES: (0, 1), tuple(reversed(JOINT_NAMES)): (1, 0)}
#: Reference samples kept ahead of the loop at most (a few seconds at 5 kHz).
_MAX_REFERENCE_SAMPLES = 50_000


class ControllerNode(Node):
    NODE_NAME = "controller"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.config = c = declare_and_check(self, self.NODE_NAME, on_live=self.apply_gains)
        self.law = make_law(c)              # controller.law (issue 11)
        self._baseline = c.law != "adaptive_nn"
        qos = loop_qos()
        self._effort_pub = self.create_publisher(JointState, EFFORT_COMMAND, qos)
        self._diag_pub = self.create_publisher(JointState, DIAGNOSTICS, qos)
        self.create_subscription(JointState, JOINT_STATES, self._on_joint_state, qos, raw=True)
        self.create_subscription(JointTrajectory, REFERENCE, self._on_reference, qos, raw=True)
        self._gate = SubscriberGate([(self._effort_pub, 1 + c.expected_recorders),
                                     (self._diag_pub, c.expected_recorders)])
        self.reference = {}                 # t_ns -> (y_r, ẏ_r, ÿ_r)
        self.pending = deque()              # samples waiting for their reference / the gate
        self.dropped = Counter()
        self.last_stamp = None
        self.steps = 0
        self._diag_every = c.diagnostics_every
        self.done = False
        self.exit_code = None
        self._state_cdr = JointStateReader(JOINT_NAMES, effort=True)
        self._reference_cdr = JointTrajectoryReader()
        self._effort_cdr = JointStateEncoder(JOINT_NAMES, position=False, velocity=False)
        self._diag_cdr = JointStateEncoder(DIAGNOSTIC_LABELS, velocity=False, effort=False)
        self._retry = steady_timer(self, 0.01, self._drain)
        self._stalled_since = None

    def apply_gains(self, config):
        """Live parameters (the gains the schema marks live: k1, k2, k3, eta,
        rho, sigma, beta, gamma, singularity_tolerance) into the running law,
        its states kept; called after a successful ``set_parameters``."""
        self.config = config
        self.law.set_gains(config)
        self.get_logger().info("gains updated")

    # -- inputs -----------------------------------------------------------------

    def _drop(self, reason: str):
        self.dropped[reason] += 1
        self.get_logger().warn(f"dropped /joint_states sample ({reason}); "
                               f"{self.dropped[reason]} so far", throttle_duration_sec=1.0)

    def _on_reference(self, data: bytes):
        try:
            t0, joint_names, points = wire.joint_trajectory(data, self._reference_cdr)
        except wire.MalformedMessage as exc:
            self.get_logger().warn(f"dropped /reference: {exc}", throttle_duration_sec=1.0)
            return
        order = _ORDERS.get(joint_names)
        if order is None:
            self.get_logger().warn(f"dropped /reference with joint_names "
                                   f"{list(joint_names)}", throttle_duration_sec=1.0)
            return
        i, j = order
        for offset, y, yd, ydd in points:
            if len(y) != 2 or len(yd) != 2:
                continue
            ydd = (ydd[i], ydd[j]) if len(ydd) == 2 else (0.0, 0.0)
            self.reference[t0 + offset] = ((y[i], y[j]), (yd[i], yd[j]), ydd)
        if len(self.reference) > _MAX_REFERENCE_SAMPLES:
            for t in sorted(self.reference)[:len(self.reference) - _MAX_REFERENCE_SAMPLES]:
                del self.reference[t]
        if self.pending:
            self._drain()

    def _on_joint_state(self, data: bytes):
        try:
            stamp, names, pos, vel, _ = wire.joint_state(self._state_cdr, data)
        except wire.MalformedMessage as exc:
            return self._drop(str(exc))
        order = _ORDERS.get(names)
        if order is None:
            return self._drop(f"joint names {list(names)}")
        if len(pos) != 2 or len(vel) != 2:
            return self._drop(f"{len(pos)} positions and {len(vel)} velocities, expected 2")
        i, j = order
        q, qdot = (pos[i], pos[j]), (vel[i], vel[j])
        if not all(math.isfinite(v) for v in (*q, *qdot)):
            return self._drop("non-finite position or velocity")
        newest = self.pending[-1][0] if self.pending else self.last_stamp
        if newest is not None and stamp <= newest:
            return self._drop(f"stamp {stamp} ns not after {newest} ns")
        if not self.pending and self._gate.is_open:
            ref = self.reference.pop(stamp, None)
            if ref is not None:               # the lockstep case: answer at once
                return self._control(stamp, q, qdot, ref)
        self.pending.append((stamp, q, qdot))
        self._drain()

    # -- the law ----------------------------------------------------------------

    def _drain(self):
        """Run the law on every pending sample whose reference is here."""
        if not self.pending:
            self._stalled_since = None
            return
        if not self._gate.check():
            return
        while self.pending:
            stamp, q, qdot = self.pending[0]
            ref = self.reference.pop(stamp, None)
            if ref is None:
                self._warn_stalled(stamp)
                return
            self.pending.popleft()
            self._control(stamp, q, qdot, ref)
        self._stalled_since = None

    def _warn_stalled(self, stamp):
        now = time.monotonic()
        if self._stalled_since is None:
            self._stalled_since = now
        elif now - self._stalled_since > 2.0:
            self._stalled_since = now
            self.get_logger().warn(f"no /reference sample for t = {stamp / NS_PER_S:.4f} s yet")

    def _control(self, stamp: int, q, qdot, ref):
        y_r, y_r_dot, y_r_ddot = ref
        report = self.steps % self._diag_every == 0
        if self._baseline:
            u, diagnostics = self.law.step(stamp / NS_PER_S, q, qdot, y_r, y_r_dot, report,
                                           y_r_ddot)
        else:
            u, diagnostics = self.law.step(stamp / NS_PER_S, q, qdot, y_r, y_r_dot, report)
        self.last_stamp = stamp
        self._effort_pub.publish(self._effort_cdr.encode(stamp, effort=u))
        if report:
            self._diag_pub.publish(self._diag_cdr.encode(stamp, diagnostics))
        self.steps += 1


def main(args=None):
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
