"""A recorded bag for the viewer: served live, or its viewing topics beside it.

``serve_bag`` (``play BAG --foxglove``; ``serve_recorded`` for ``run
--headless --foxglove``) needs no ROS: the bag's messages are fed to a
``LiveView`` at the player node's timing; with ``loop`` the clients' buffers
are cleared and the bag is served again.  ``add_viewer_topics`` (``run
--viewer-topics``) samples the viewing topics as the live viewer does into
``viewer/viewer.mcap`` beside the bag, not into it: ROS readers accept only
ros2msg/ros2idl schemas there (docs/LIVE_VIEW.md).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from foxglove.messages import FrameTransforms, SceneUpdate
from mcap.writer import CompressionType, Writer

from delayed_arm_sim.bag import open_bag
from delayed_arm_sim.interface.topics import EFFORT_COMMAND, LOOP_TOPICS
from delayed_arm_sim.viewer import DEFAULT_PORT
from delayed_arm_sim.viewer.live import LiveView
from delayed_arm_sim.viewer.scene import (
    SCENE_TOPIC,
    SERIES_SCHEMA,
    SERIES_TOPIC,
    TF_TOPIC,
    VIEWER_TOPICS,
    ArmGeometry,
    ViewState,
    viewing_messages,
)

#: Sleep at most this long at once, to notice a stop request.
MAX_SLEEP = 0.05


def serve_bag(path, rate: float = 1.0, loop: bool = False, port: int = DEFAULT_PORT,
              topics=None, stop=lambda: False, announce=True, on_start=None) -> int:
    """Serve ``path`` until done (or ``stop()``); returns the messages fed.

    Raises ``BagError``/``ValueError`` for a bad bag or topic, and
    ``ViewerError`` if the port cannot be served, each with one line.
    """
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
        while True:
            count = feed_paced(view, bag, selected, rate, stop)
            fed += abs(count)
            if count <= 0 or not loop:         # stopped, an empty bag, or played once
                break
            view.clear()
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


def serve_recorded(view: LiveView, bag_dir, stop) -> None:
    """A ``run --headless --foxglove`` bag, served to ``view`` at real time
    (until ``stop``)."""
    if (bag_dir / "metadata.yaml").exists():
        feed_paced(view, open_bag(bag_dir, recover=True), list(LOOP_TOPICS), 1.0,
                   stop=lambda: bool(stop))


#: Beside the bag, in a folder of its own: the bag directory holds exactly one
#: ``*.mcap`` (rosbag2's layout, docs/INTERFACES.md).
VIEWER_FILE = "viewer/viewer.mcap"
#: 50 samples per simulated second.
PERIOD_NS = 20_000_000


def add_viewer_topics(bag_dir, period_ns: int = PERIOD_NS) -> int:
    """Write ``bag_dir/viewer/viewer.mcap``; returns the samples written."""
    bag = open_bag(bag_dir, recover=True)
    geometry = ArmGeometry.from_bag(bag)
    target = Path(bag_dir) / VIEWER_FILE
    target.parent.mkdir(exist_ok=True)
    partial = target.with_name(target.name + ".tmp")
    state = ViewState(geometry)
    added = 0
    try:
        with open(partial, "wb") as dst:
            writer = Writer(dst, compression=CompressionType.ZSTD)
            writer.start(profile="", library="delayed_arm_sim")
            own = {}
            for topic, cls in ((TF_TOPIC, FrameTransforms), (SCENE_TOPIC, SceneUpdate)):
                schema = cls.get_schema()
                own[topic] = writer.register_channel(
                    topic, "protobuf",
                    writer.register_schema(schema.name, schema.encoding, schema.data))
            own[SERIES_TOPIC] = writer.register_channel(
                SERIES_TOPIC, "json", writer.register_schema(
                    SERIES_SCHEMA["title"], "jsonschema", json.dumps(SERIES_SCHEMA).encode()))
            next_ns = 0
            for message in bag.messages():
                state.update(message.topic, message.data, message.log_time_ns)
                # on the command of t_k: the sample of t_k with the u that answers it
                if message.topic != EFFORT_COMMAND or message.log_time_ns < next_ns:
                    continue
                sample = state.sample()
                if sample is None or sample.t_ns != message.log_time_ns:
                    continue
                t = sample.t_ns
                for topic, m in viewing_messages(sample, geometry).items():
                    data = json.dumps(m).encode() if topic == SERIES_TOPIC else m.encode()
                    writer.add_message(own[topic], t, data, t)
                added += 1
                next_ns = t + period_ns
            writer.finish()
        os.replace(partial, target)
    finally:
        if partial.exists():
            partial.unlink()
    return added
