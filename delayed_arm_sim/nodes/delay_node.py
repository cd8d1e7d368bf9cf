"""Node ``delay``: relays a JointState topic with a transport delay in simulated time.

Two instances make the loop's delays: ``feedback_delay``
(``/joint_states`` -> ``/feedback_delay/joint_states``, read by the controller)
and ``command_delay`` (``/effort_command`` -> ``/command_delay/effort_command``,
read by the plant); their parameters are the sections of those names, and the
node's name picks its route: start it as ``ros2 run delayed_arm_sim delay
--ros-args -r __node:=feedback_delay`` (or ``command_delay``).

In lockstep the arrival of the input message stamped t_k is sample time t_k:
the relay publishes, stamped t_k, the position, velocity and effort of the
newest input message available at t_k (``core.transport_delay``), or the
initial value before the first (feedback: the sample of t_0; commands: zero
torque).  With a delay of zero that is the input message itself.  With a
``run_id`` it takes only input that carries it (header.frame_id), and its
output carries it too.
"""

from __future__ import annotations

import math
from collections import deque

from sensor_msgs.msg import JointState

from delayed_arm_sim.core.params import ParameterError
from delayed_arm_sim.core.transport_delay import TransportDelay
from delayed_arm_sim.interface.cdr import JointStateEncoder, JointStateReader
from delayed_arm_sim.interface.topics import DELAY_ROUTES, JOINT_NAMES, joint_order
from delayed_arm_sim.ros import wire
from delayed_arm_sim.ros.loop_node import LoopNode
from delayed_arm_sim.ros.main import run_node


class DelayNode(LoopNode):
    NODE_NAME = "delay"

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        c = self.config
        self.input, self.output = DELAY_ROUTES[self.get_name()]
        self.relay = TransportDelay(c, c.control_period_ns, width=6)
        self._pub = None                    # made once the input has a publisher
        source = self.loop_subscription(JointState, self.input, self._on_message)
        self._reader = JointStateReader(JOINT_NAMES, frame_id=c.run_id)
        self._present = None                # which of position/velocity/effort the topic has
        self._encoder = None
        self._waiting = deque()             # output held until its publisher is made
        self.last_stamp = None
        self.relayed = 0
        self._open = False
        self.follow_run_end()
        self.wait_for([self.publisher_of(source)], self._make_publisher,
                      f"relaying {self.input} -> {self.output} (model {c.model})",
                      f"a reader of {self.output}")

    def parameter_section(self) -> str:
        """The relay's section is its name, one of ``DELAY_ROUTES``."""
        name = self.get_name()
        if name not in DELAY_ROUTES:
            raise ParameterError(f"node name {name!r}: must be one of {', '.join(DELAY_ROUTES)} "
                                 f"(--ros-args -r __node:=feedback_delay)")
        return name

    def _on_message(self, data: bytes):
        try:
            stamp, names, *arrays = wire.joint_state(self._reader, data)
        except wire.Refused as exc:
            return self.drop(self.input, str(exc))
        present = tuple(len(a) == 2 for a in arrays)
        if any(len(a) not in (0, 2) for a in arrays):
            return self.drop(self.input, "arrays of other than 0 or 2 values")
        order = joint_order(names)
        if order is None:
            return self.drop(self.input, f"joint names {list(names)}")
        if self._present is None:
            self._present = present
            run_id = self.config.run_id
            self._encoder = JointStateEncoder(JOINT_NAMES, *present, frame_id=run_id)
            # its fast path, from now on
            self._reader = JointStateReader(JOINT_NAMES, *present, frame_id=run_id)
        elif present != self._present:
            return self.drop(self.input, f"fields {present}, expected {self._present}")
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return self.drop(self.input, f"stamp {stamp} ns not after {self.last_stamp} ns")
        i, j = order
        values = []
        for a in arrays:
            values += (a[i], a[j]) if a else (0.0, 0.0)
        if not all(math.isfinite(v) for v in values):
            return self.drop(self.input, "non-finite value")
        self.last_stamp = stamp
        held = self.relay.sample(stamp, values).tolist()
        out = self._encoder.encode(
            stamp, *((held[2 * f], held[2 * f + 1]) if has else None
                     for f, has in enumerate(self._present)))
        if self._waiting or not self._open:
            self._waiting.append(out)       # flushed once its publisher is made
        else:
            self._pub.publish(out)
            self.relayed += 1

    def _make_publisher(self):
        self._pub = self.loop_publisher(JointState, self.output)
        self.wait_for([(f"a reader of {self.output}",
                        lambda: self._pub.get_subscription_count() >= 1),
                       *self.recorders_of(self._pub)], self._flush)

    def _flush(self):
        self._open = True
        while self._waiting:
            self._pub.publish(self._waiting.popleft())
            self.relayed += 1


def main(args=None):
    return run_node(DelayNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
