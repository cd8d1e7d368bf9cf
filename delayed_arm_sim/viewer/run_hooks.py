"""What ``delayed-arm run --foxglove`` / ``--viewer-topics`` add to a run.

- ``open_view``: the live server, started before the run (a port in use ends
  the command before anything is written), its URL printed;
- in-process runs feed it from the recorder's callback (``Recorder(tap=...)``),
  which already holds every loop message: one call per message that stores a
  reference, nothing more unless a client subscribed to that topic;
- ``--processes`` runs feed it from a node of the parent process
  (``RosTap``), which subscribes to the loop topics on the run's domain;
- ``--headless`` runs compute the whole run at once, so the bag it wrote is
  served afterwards, paced at real time (``serve_recorded``), as
  ``play BAG --foxglove`` would serve it;
- ``--viewer-topics``: the viewing topics written beside the finished bag
  (``bag_topics.add_viewer_topics``).
"""

from __future__ import annotations

import threading

from delayed_arm_sim.interface.topics import LOOP_TOPICS
from delayed_arm_sim.viewer.live import LiveView, ViewerError  # noqa: F401 (re-export)
from delayed_arm_sim.viewer.scene import ArmGeometry


def open_view(port: int | None, tree, processes: bool = False) -> LiveView | None:
    """The live server of a run (None without ``--foxglove``); raises ViewerError.

    With ``processes`` the viewer's node (``RosTap``) is one more subscriber
    of every loop topic: ``expected_recorders`` is raised by one in ``tree``,
    so that no publisher takes it for the recorder and starts without it.
    """
    if port is None:
        return None
    from delayed_arm_sim.core.params import SHARED, experiment_configs
    if processes:
        tree[SHARED]["expected_recorders"] += 1
    view = LiveView(LOOP_TOPICS, ArmGeometry.from_config(experiment_configs(tree)[0]),
                    port=port)
    view.announce()
    return view


def serve_recorded(view: LiveView | None, bag_dir, stop) -> None:
    """A headless run's bag, served to ``view`` at real time (until ``stop``)."""
    if view is None or not (bag_dir / "metadata.yaml").exists():
        return
    from delayed_arm_sim.bag import open_bag
    from delayed_arm_sim.viewer.bag_play import feed_paced
    feed_paced(view, open_bag(bag_dir, recover=True), list(LOOP_TOPICS), 1.0,
               stop=lambda: bool(stop))


def add_viewer_topics(bag_dir, enabled: bool) -> None:
    """``--viewer-topics``: viewer.mcap beside a bag; a failure is one line on
    stderr (the bag itself is untouched)."""
    if enabled and (bag_dir / "metadata.yaml").exists():
        import sys

        from delayed_arm_sim.viewer.bag_topics import add_viewer_topics as add
        try:
            add(bag_dir)
        except (OSError, ValueError) as exc:          # BagError is a ValueError
            print(f"delayed-arm run: --viewer-topics: {exc}", file=sys.stderr)


class RosTap:
    """A node of this process feeding ``view`` from the loop topics (``--processes``)."""

    def __init__(self, env: dict, view: LiveView):
        import rclpy
        from rclpy.context import Context

        from delayed_arm_sim.nodes.recorder_node import cdr_stamp_ns
        from delayed_arm_sim.ros.executor import make_executor
        from delayed_arm_sim.ros.qos import loop_qos
        from delayed_arm_sim.ros.wire import message_class

        from delayed_arm_sim.ros.isolation import scoped_environ

        self._rclpy = rclpy
        self.context = Context()
        with scoped_environ(env):    # the run's discovery settings, for rcl's init only
            rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]),
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node("foxglove_view", context=self.context)
        tap = view.tap

        def callback(topic):
            return lambda data: tap(topic, data, cdr_stamp_ns(data))

        for topic, type_name in LOOP_TOPICS.items():
            self.node.create_subscription(message_class(type_name), topic, callback(topic),
                                          loop_qos(), raw=True)
        self.executor = make_executor([self.node], context=self.context)
        self._done = False
        self._thread = threading.Thread(target=self._spin, name="foxglove-tap", daemon=True)
        self._thread.start()

    def _spin(self):
        from delayed_arm_sim.ros.executor import spin_until
        try:
            spin_until(self.executor, lambda: self._done)
        except Exception:            # a shut-down context: the run is over
            pass

    def close(self):
        self._done = True
        self._thread.join(timeout=2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)
