"""Node ``controller``: the control law between ``/joint_states`` and ``/effort_command``.

For each ``/joint_states`` sample t_k it takes the ``/reference`` sample of the
same time, runs the law ``controller.law`` names (``core.law_interface``: the
paper's, a baseline or a plug-in) and publishes u_k on
``/effort_command`` stamped t_k, and the internal signals on
``/controller/diagnostics`` (on every ``diagnostics_every``-th sample): a
``sensor_msgs/JointState`` stamped t_k whose
``name`` lists the signal labels (the law's ``DIAGNOSTIC_LABELS``) and whose
``position`` holds their values.  A sample whose reference has not arrived yet
waits for it.  Bad samples are dropped, counted, and warned about; so are,
with a ``run_id``, messages that do not carry it (header.frame_id), and what
the controller publishes carries it.  It makes its publishers once a plant and
a reference publish, answers once its commands have a reader, and ends with
the plant's end (``LoopNode.follow_run_end``).
"""

from __future__ import annotations

import bisect
import math
import operator
import time
from collections import deque

from delayed_arm_sim.ros.loop_node import LoopNode
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from delayed_arm_sim.core.law_interface import Controller, carries_diagnostics
from delayed_arm_sim.core.params import MAX_REFERENCE_AHEAD
from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.ros import wire
from delayed_arm_sim.interface.cdr import JointStateEncoder, JointStateReader, JointTrajectoryReader
from delayed_arm_sim.interface.topics import (
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    REFERENCE,
    joint_order,
)
from delayed_arm_sim.ros.executor import steady_timer
from delayed_arm_sim.ros.main import run_node

#: Reference samples kept ahead of the loop at most: what the reference may
#: publish ahead (its lookahead and one message, both bounded by
#: ``MAX_REFERENCE_AHEAD``) with room to spare.  Past it, the samples farthest
#: in the future go first: the loop needs the earliest.
_MAX_REFERENCE_SAMPLES = 3 * MAX_REFERENCE_AHEAD
#: Samples waiting for their reference at most.
_MAX_PENDING = 10_000
#: The stamp of a waiting sample (stamp, q, q̇), for ``bisect``.
_STAMP = operator.itemgetter(0)


class ControllerNode(LoopNode):
    NODE_NAME = "controller"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, on_live=self.apply_gains, **kwargs)
        c = self.config
        self.law = Controller(c)            # controller.law
        states = self.loop_subscription(JointState, JOINT_STATES, self._on_joint_state)
        references = self.loop_subscription(JointTrajectory, REFERENCE, self._on_reference)
        self.answering = False              # once the plant (and recorders) read the commands
        self.follow_run_end()
        # the commands' writer only once a plant and a reference are there, so
        # that the plant's first step waits for the whole loop
        self.wait_for([self.publisher_of(states), self.publisher_of(references)],
                      self._make_publishers,
                      f"answering {JOINT_STATES} on {EFFORT_COMMAND}",
                      f"a reader of {EFFORT_COMMAND}")
        self.reference = {}                 # t_ns -> (y_r, ẏ_r, ÿ_r)
        self.pending = deque()              # samples waiting for their reference or a reader
        self.last_stamp = None
        self.steps = 0
        self.nonfinite = None               # the first non-finite command's one line
        self._diag_every = c.diagnostics_every
        run_id = c.run_id
        self._state_cdr = JointStateReader(JOINT_NAMES, effort=True, frame_id=run_id)
        self._reference_cdr = JointTrajectoryReader(frame_id=run_id)
        self._effort_cdr = JointStateEncoder(JOINT_NAMES, position=False, velocity=False,
                                             frame_id=run_id)
        self._diag_cdr = JointStateEncoder(self.law.law.labels, velocity=False, effort=False,
                                           frame_id=run_id)
        self._retry = steady_timer(self, 0.01, self._drain)
        self._stalled_since = None

    def _make_publishers(self):
        self._effort_pub = self.loop_publisher(JointState, EFFORT_COMMAND)
        self._diag_pub = self.loop_publisher(JointState, DIAGNOSTICS)
        self.wait_for([(f"a reader of {EFFORT_COMMAND}",
                        lambda: self._effort_pub.get_subscription_count() >= 1),
                       *self.recorders_of(self._effort_pub, self._diag_pub)],
                      self._answer)

    def _answer(self):
        self.answering = True
        self._drain()

    def apply_gains(self, config):
        """Live parameters (those the table marks live) into the running law,
        its states kept; called after a successful ``set_parameters``."""
        self.config = config
        self.law.set_gains(config)
        self.get_logger().info("gains updated")

    # -- inputs -----------------------------------------------------------------

    def _drop(self, reason: str):
        self.drop(JOINT_STATES, reason)

    def _on_reference(self, data: bytes):
        try:
            t0, joint_names, points = wire.joint_trajectory(data, self._reference_cdr)
        except wire.Refused as exc:
            return self.drop(REFERENCE, str(exc))
        order = joint_order(joint_names) if joint_names else None
        if order is None:
            return self.drop(REFERENCE, f"joint_names {list(joint_names)}")
        i, j = order
        past = -1 if self.last_stamp is None else self.last_stamp
        for offset, y, yd, ydd in points:
            if len(y) != 2 or len(yd) != 2 or t0 + offset <= past:
                continue                  # a sample of a step already taken is never used
            ydd = (ydd[i], ydd[j]) if len(ydd) == 2 else (0.0, 0.0)
            self.reference[t0 + offset] = ((y[i], y[j]), (yd[i], yd[j]), ydd)
        excess = len(self.reference) - _MAX_REFERENCE_SAMPLES
        if excess > 0:
            for t in sorted(self.reference)[-excess:]:
                del self.reference[t]
            self.drop(REFERENCE, f"samples beyond {_MAX_REFERENCE_SAMPLES:,} ahead "
                                 f"(the latest go)", count=excess)
        if self.pending:
            self._drain()

    def _on_joint_state(self, data: bytes):
        try:
            stamp, names, pos, vel, _ = wire.joint_state(self._state_cdr, data)
        except wire.Refused as exc:
            return self._drop(str(exc))
        order = joint_order(names) if names else None
        if order is None:
            return self._drop(f"joint names {list(names)}")
        if len(pos) != 2 or len(vel) != 2:
            return self._drop(f"{len(pos)} positions and {len(vel)} velocities, expected 2")
        i, j = order
        q, qdot = (pos[i], pos[j]), (vel[i], vel[j])
        if not all(math.isfinite(v) for v in (*q, *qdot)):
            return self._drop("non-finite position or velocity")
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return self._drop(f"stamp {stamp} ns not after {self.last_stamp} ns")
        if not self.pending and self.answering:
            ref = self.reference.pop(stamp, None)
            if ref is not None:               # the lockstep case: answer at once
                return self._control(stamp, q, qdot, ref)
        self._queue(stamp, q, qdot)
        self._drain()

    def _queue(self, stamp, q, qdot):
        """Keep the waiting samples in stamp order, one per stamp (the latest),
        at most ``_MAX_PENDING``: a sample stamped in the future (another
        node's) waits at the back and never blocks the loop's own samples."""
        pending = self.pending
        if not pending or pending[-1][0] < stamp:
            pending.append((stamp, q, qdot))
        else:
            i = bisect.bisect_left(pending, stamp, key=_STAMP)
            if i < len(pending) and pending[i][0] == stamp:
                pending[i] = (stamp, q, qdot)
            else:
                pending.insert(i, (stamp, q, qdot))
        if len(pending) > _MAX_PENDING:
            dropped = pending.pop()
            self._drop(f"more than {_MAX_PENDING} samples waiting; "
                       f"dropped the latest, stamped {dropped[0]} ns")

    # -- the law ----------------------------------------------------------------

    def _drain(self):
        """Run the law on every pending sample whose reference is here."""
        if not self.pending:
            self._stalled_since = None
            return
        if not self.answering:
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
            self.get_logger().warn(f"no /reference sample for t = {ns_to_seconds(stamp):.4f} s yet")

    def _control(self, stamp: int, q, qdot, ref):
        y_r, y_r_dot, y_r_ddot = ref
        report = carries_diagnostics(self.steps, self._diag_every)
        u, diagnostics = self.law.step(ns_to_seconds(stamp), q, qdot, y_r, y_r_dot, report,
                                       y_r_ddot)
        self.last_stamp = stamp
        if self.nonfinite is None and not (math.isfinite(u[0]) and math.isfinite(u[1])):
            self.nonfinite = (f"the control law diverged at t = {ns_to_seconds(stamp):.4f} s: "
                              f"non-finite command ({u[0]}, {u[1]}) of the law {self.law.law.name}")
            self.get_logger().error(self.nonfinite)
        self._effort_pub.publish(self._effort_cdr.encode(stamp, effort=u))
        if report:
            self._diag_pub.publish(self._diag_cdr.encode(stamp, diagnostics))
        self.steps += 1


def main(args=None):
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
