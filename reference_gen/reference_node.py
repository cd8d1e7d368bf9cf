"""Node ``reference``: y_r, ẏ_r, ÿ_r on ``/reference``, ahead of simulated time.

Each ``trajectory_msgs/JointTrajectory`` carries ``preview_points`` samples of
the control grid, T_s apart: points[0] at header.stamp and the rest as a
preview (docs/INTERFACES.md).  The node keeps the published samples at least
``lookahead`` of simulated time ahead of ``/clock``, so in lockstep the
controller finds the sample for every tick already there and the reference
is off the loop's critical path.  It publishes its first ``lookahead`` at
once (transient-local: a controller started later still gets it), and at
the plant's end publishes what the plant's last /clock makes due, answers
and ends (``LoopNode.follow_run_end``).

One ``/clock`` message causes a bounded amount of work: the clock the node
catches up to is held within ``CATCH_UP`` of what it has already published,
so a ``/clock`` far in the future (another node's, say ``sec = 2**31 - 1``)
publishes at most ``lookahead + CATCH_UP`` of samples, and the rest of the
executor (timers, the stop flag) runs between messages.  Such a clock is
counted in ``clock_ahead``.  (In lockstep /clock never passes the published
samples; a free-running plant that outran the reference catches up over a
few messages.)  With a ``run_id`` its messages carry it (header.frame_id);
/clock, which has no header, is taken from anyone (bounded, as above).
"""

from __future__ import annotations

from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.interface.cdr import JointTrajectoryEncoder
from delayed_arm_sim.interface.topics import CLOCK, JOINT_NAMES, LAST_CLOCK, REFERENCE
from delayed_arm_sim.ros import wire
from delayed_arm_sim.ros.loop_node import LoopNode, end_counts
from delayed_arm_sim.ros.main import run_node
from reference_gen.reference import PreviewSchedule, ReferenceTrajectory

#: Simulated ns past the published samples that one /clock may move the node.
CATCH_UP_NS = 100_000_000


class ReferenceNode(LoopNode):
    NODE_NAME = "reference"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        c = self.config
        self.trajectory = ReferenceTrajectory(c)
        self._pub = self.loop_publisher(JointTrajectory, REFERENCE)
        self.loop_subscription(Clock, CLOCK, self._on_clock)
        self.schedule = PreviewSchedule(c.control_period_ns, c.preview_points, c.lookahead_ns)
        self.clock_ns = 0
        self.clock_ahead = 0                # /clock messages beyond what was published + lookahead
        self.started = False
        self._cdr = JointTrajectoryEncoder(
            JOINT_NAMES, [j * c.control_period_ns for j in range(c.preview_points)],
            frame_id=c.run_id)
        self.follow_run_end()
        self.wait_for(self.recorders_of(self._pub), self._start,
                      f"publishing {REFERENCE}, {ns_to_seconds(c.lookahead_ns):g} s ahead of {CLOCK}")

    def _start(self):
        self.started = True
        self._publish_ahead()

    def _on_clock(self, data: bytes):
        try:
            self.clock_ns = wire.clock(data)
        except wire.MalformedMessage as exc:
            return self.drop(CLOCK, str(exc))
        if self.started:
            self._publish_ahead()

    def before_end(self, status):
        """The samples due at the plant's last /clock, whether or not that
        /clock has arrived yet: the run's /reference is the same every time."""
        self.clock_ns = max(self.clock_ns, int(end_counts(status).get(LAST_CLOCK, 0)))
        if self.started:
            self._publish_ahead()

    @property
    def next_step(self) -> int:
        """First grid step not yet published."""
        return self.schedule.next_step

    def _publish_ahead(self):
        """Publish chunks until the samples reach lookahead past /clock, at most
        lookahead + CATCH_UP of them per call (see the module docstring)."""
        published_ns = self.schedule.next_step * self.config.control_period_ns
        clock_ns = self.clock_ns
        if clock_ns > published_ns + CATCH_UP_NS:
            self.clock_ahead += 1
            self.get_logger().warn(
                f"/clock {clock_ns / 1e9:.4f} s is beyond the published samples "
                f"({published_ns / 1e9:.4f} s); catching up by at most {CATCH_UP_NS / 1e9:g} s "
                f"per message ({self.clock_ahead} so far)", throttle_duration_sec=1.0)
            clock_ns = published_ns + CATCH_UP_NS
        for first_step in self.schedule.due(clock_ns):
            self._pub.publish(self.chunk(first_step))

    def chunk(self, first_step: int) -> bytes:
        """CDR of the message with the samples of steps first_step .. + preview_points − 1."""
        return self._cdr.encode(first_step * self.config.control_period_ns,
                                self.trajectory.chunk(first_step, self._cdr.points))


def main(args=None):
    return run_node(ReferenceNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
