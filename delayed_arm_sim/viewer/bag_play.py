"""``delayed-arm play BAG --foxglove``: a bag served to Foxglove at ``--rate``.

No ROS: the bag's messages, in stamp (log time) order, are fed to a
``LiveView`` each at ``first wall time + (stamp − first stamp) / rate``, the
player node's timing; the loop topics go to clients subscribed to them, the
viewing topics are built at the viewer's rate.  With ``loop`` the clients are
told to clear their buffers (``clearSession``: time starts over) and the bag
is served again from its start.
"""

from __future__ import annotations

import time

from delayed_arm_sim.bag import open_bag
from delayed_arm_sim.viewer import DEFAULT_PORT
from delayed_arm_sim.viewer.live import LiveView
from delayed_arm_sim.viewer.scene import VIEWER_TOPICS, ArmGeometry

#: Sleep at most this long at once, to notice a stop request.
MAX_SLEEP = 0.05


def serve_bag(path, rate: float = 1.0, loop: bool = False, port: int = DEFAULT_PORT,
              topics=None, stop=lambda: False, announce=True, on_start=None) -> int:
    """Serve ``path`` until done (or ``stop()``); returns the messages fed.

    Raises ``BagError``/``ValueError`` for a bad bag, rate or topic, and
    ``ViewerError`` if the port cannot be served, each with one line.
    """
    if not 0 < float(rate) < float("inf"):
        raise ValueError(f"--rate: must be a number > 0, got {rate!r}")
    bag = open_bag(path, recover=True)
    ros = {t: v[0] for t, v in bag.topics.items() if t not in VIEWER_TOPICS}
    for topic in topics or ():
        if topic not in ros:
            raise ValueError(f"--topics: {topic} is not in bag {path}")
    selected = list(topics or ros)
    fed = 0
    with LiveView({t: ros[t] for t in selected}, ArmGeometry.from_bag(bag), port=port) as view:
        if announce:
            view.announce()
        if on_start is not None:
            on_start(view)
        first_pass = True
        while first_pass or loop:
            if not first_pass:
                view.clear()
            first_pass = False
            count = feed_paced(view, bag, selected, rate, stop)
            fed += abs(count)
            if count <= 0:                     # stopped, or an empty bag
                break
    return fed


def feed_paced(view, bag, topics, rate: float, stop) -> int:
    """One pass over ``bag``, each message fed at its stamp's wall time over
    ``rate``; the messages fed, negated if ``stop()`` cut the pass short."""
    scale = 1.0 / (float(rate) * 1e9)
    first = start = None
    fed = 0
    for message in bag.messages(topics):
        if first is None:
            first, start = message.log_time_ns, time.monotonic()
        due = start + (message.log_time_ns - first) * scale
        while True:
            if stop():
                return -fed
            left = due - time.monotonic()
            if left <= 0.0005:
                break
            time.sleep(min(left, MAX_SLEEP))
        view.tap(message.topic, message.data, message.log_time_ns)
        fed += 1
    return fed
