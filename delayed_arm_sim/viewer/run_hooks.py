"""What ``delayed-arm run --foxglove`` / ``--viewer-topics`` add to a run.

- ``open_view``: the live server, started before the run (a port in use ends
  the command before anything is written), its URL printed;
- in-process runs feed it from the recorder's callback (``Recorder(tap=...)``),
  which already holds every loop message: one call per message that stores a
  reference, nothing more unless a client subscribed to that topic;
- ``--processes`` runs feed it from the parent's node on the run's domain
  (``processes._Watch``), which subscribes to the loop topics;
- ``--headless`` runs compute the whole run at once, so the bag it wrote is
  served afterwards, paced at real time (``serve_recorded``), as
  ``play BAG --foxglove`` would serve it;
- ``--viewer-topics``: the viewing topics written beside the finished bag
  (``bag_topics.add_viewer_topics``).
"""

from __future__ import annotations

import sys

from delayed_arm_sim.interface.topics import LOOP_TOPICS
from delayed_arm_sim.viewer.live import LiveView
from delayed_arm_sim.viewer.scene import ArmGeometry


def open_view(port: int, tree, processes: bool = False) -> LiveView:
    """The live server of a run; raises ViewerError.

    With ``processes`` the parent's node is one more subscriber of every loop
    topic: ``expected_recorders`` is raised by one in ``tree``, so that no
    publisher takes it for the recorder and starts without it.
    """
    from delayed_arm_sim.core.params import SHARED, experiment_configs
    if processes:
        tree[SHARED]["expected_recorders"] += 1
    view = LiveView(LOOP_TOPICS, ArmGeometry.from_config(experiment_configs(tree)[0]),
                    port=port)
    view.announce()
    return view


def serve_recorded(view: LiveView, bag_dir, stop) -> None:
    """A headless run's bag, served to ``view`` at real time (until ``stop``)."""
    if not (bag_dir / "metadata.yaml").exists():
        return
    from delayed_arm_sim.bag import open_bag
    from delayed_arm_sim.viewer.bag_play import feed_paced
    feed_paced(view, open_bag(bag_dir, recover=True), list(LOOP_TOPICS), 1.0,
               stop=lambda: bool(stop))


def add_viewer_topics(bag_dir) -> None:
    """``--viewer-topics``: viewer.mcap beside a bag; a failure is one line on
    stderr (the bag itself is untouched)."""
    if (bag_dir / "metadata.yaml").exists():
        from delayed_arm_sim.viewer.bag_topics import add_viewer_topics as add
        try:
            add(bag_dir)
        except (OSError, ValueError) as exc:          # BagError is a ValueError
            print(f"delayed-arm run: --viewer-topics: {exc}", file=sys.stderr)
