"""Node ``plant``: the delayed two-link arm on simulated time.

Publishes ``/clock`` and ``/joint_states`` stamped t_k = k · T_s and integrates
with the effort held from ``/effort_command``.  In lockstep (the default) it
advances from t_k to t_{k+1} only on the command stamped t_k; free-running, it
steps on a wall-clock timer and holds the latest command.  The physics is
``delayed_arm_sim.core.simulator``; this file only moves messages.  At its
end (the duration, a divergence, the command timeout) it publishes the run's
end on ``/run_end`` (``LoopNode.announce_end``).  With a
``run_id`` its /joint_states carry it (header.frame_id) and a command without
it is refused.
"""

from __future__ import annotations

import math
import time

from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from delayed_arm_sim.core.simulator import DivergenceError, PlantSimulator
from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.interface.cdr import ClockEncoder, JointStateEncoder, JointStateReader
from delayed_arm_sim.interface.topics import CLOCK, EFFORT_COMMAND, JOINT_NAMES, JOINT_STATES
from delayed_arm_sim.interface.topics import LAST_CLOCK, RUN_END, joint_order
from delayed_arm_sim.ros import wire
from delayed_arm_sim.ros.executor import steady_timer
from delayed_arm_sim.ros.loop_node import LoopNode
from delayed_arm_sim.ros.main import run_node


class PlantNode(LoopNode):
    NODE_NAME = "plant"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        c = self.config
        self.sim = PlantSimulator(c)
        self._clock_pub = self.loop_publisher(Clock, CLOCK)
        self._state_pub = self.loop_publisher(JointState, JOINT_STATES)
        commands = self.loop_subscription(JointState, EFFORT_COMMAND, self._on_command)
        self._clock_every = c.clock_every
        self.total_steps = c.steps
        self.error = None
        self.started_at = self.finished_at = None   # monotonic s of the first and last step
        self._u = (0.0, 0.0)                # latest command (free-running)
        self._awaiting = False
        self._sent_at = 0.0
        self._warned_at = 0.0
        self._clock_cdr = ClockEncoder()
        self._state_cdr = JointStateEncoder(JOINT_NAMES, frame_id=c.run_id)
        self._command_cdr = JointStateReader(JOINT_NAMES, position=False, velocity=False,
                                             frame_id=c.run_id)
        # lockstep: the first step once a controller (or the relay before it)
        # publishes commands, and the readers asked for (a recorder, the reference)
        needs = self.recorders_of(self._state_pub, self._clock_pub)
        if c.lockstep:
            needs.insert(0, self.publisher_of(commands))
            if c.clock_readers:
                n = c.clock_readers
                needs.append((f"{n} reader{'s' * (n > 1)} of {CLOCK}",
                              lambda: self._clock_pub.get_subscription_count() >= n))
        self.wait_for(needs, self._start,
                      f"T_s = {ns_to_seconds(c.control_period_ns)} s, "
                      f"{'lockstep' if c.lockstep else 'free-running'}, "
                      f"duration {c.duration or 'unbounded'} s; first step")

    # -- start, stop ------------------------------------------------------------

    def _start(self):
        self.started_at = time.monotonic()
        c = self.config
        if c.lockstep:
            self._watchdog = steady_timer(self, min(0.5, c.command_timeout / 2),
                                          self._check_timeout)
        else:
            self._step_timer = steady_timer(self, ns_to_seconds(c.control_period_ns),
                                            self._free_step)
        self._publish_sample()

    def _finish(self, code: int, error: str | None = None):
        sim = self.sim
        text = error or f"finished: {sim.k} steps, t = {sim.t:.4f} s"
        if error:
            self.get_logger().error(error)
        self.error = error
        self.finished_at = time.monotonic()
        self._awaiting = False
        last_clock = (self._clock_pub.count - 1) * self._clock_every * self.config.control_period_ns
        self.announce_end(code == 0, text, {LAST_CLOCK: max(last_clock, 0)})
        if not error:
            self.get_logger().info(f"{text}; end published on {RUN_END}")
        self.done = True
        self.exit_code = code

    # -- one step ---------------------------------------------------------------

    def _publish_sample(self):
        sim = self.sim
        t_ns = sim.t_ns
        if sim.k % self._clock_every == 0:
            self._clock_pub.publish(self._clock_cdr.encode(t_ns))
        q1, q2, v1, v2 = sim.state
        self._sent_at = time.monotonic()
        self._awaiting = True
        self._state_pub.publish(self._state_cdr.encode(t_ns, (q1, q2), (v1, v2), sim.effort))

    def _advance(self, u1: float, u2: float):
        try:
            self.sim.step(u1, u2)
        except DivergenceError as exc:
            self._finish(1, str(exc))
            return
        if self.total_steps is not None and self.sim.k >= self.total_steps:
            return self._finish(0)
        self._publish_sample()

    def _free_step(self):
        if not self.done:
            self._advance(*self._u)

    # -- commands ---------------------------------------------------------------

    def _on_command(self, data: bytes):
        try:
            stamp, names, _, _, effort = wire.joint_state(self._command_cdr, data)
        except wire.Refused as exc:
            return self.drop(EFFORT_COMMAND, str(exc))
        if len(effort) != 2:
            return self.drop(EFFORT_COMMAND, f"{len(effort)} efforts, expected 2")
        order = joint_order(names)
        if order is None:
            return self.drop(EFFORT_COMMAND, f"unknown joint names {list(names)}")
        u1, u2 = effort[order[0]], effort[order[1]]
        finite = math.isfinite(u1) and math.isfinite(u2)
        if not self.config.lockstep:
            if not finite:
                return self.drop(EFFORT_COMMAND, "non-finite effort")
            self._u = (u1, u2)
            return
        if not self._awaiting or stamp != self.sim.t_ns:
            return self.drop(EFFORT_COMMAND, f"stamp {stamp} ns, awaiting {self.sim.t_ns} ns")
        # the command the loop waits for: a non-finite one means the law has
        # diverged, which the simulator reports as divergence (not bad input)
        self._awaiting = False
        if not finite:
            return self._finish(1, f"the control law diverged at t = {self.sim.t:.4f} s: "
                                   f"/effort_command u = ({u1}, {u2}) is not finite")
        self._advance(u1, u2)

    def _check_timeout(self):
        if not self._awaiting:
            return
        now = time.monotonic()
        waited = now - self._sent_at
        if waited >= self.config.command_timeout_limit:
            self._finish(1, f"no /effort_command for t = {self.sim.t:.4f} s within "
                            f"command_timeout_limit {self.config.command_timeout_limit} s; "
                            f"stopping")
        elif waited >= self.config.command_timeout and now - self._warned_at >= 1.0:
            self._warned_at = now
            self.get_logger().warn(f"waiting {waited:.1f} s for /effort_command stamped "
                                   f"t = {self.sim.t:.4f} s")


def main(args=None):
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
