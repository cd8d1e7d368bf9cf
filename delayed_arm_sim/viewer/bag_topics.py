"""``run --viewer-topics``: the viewing topics of a finished run, beside its bag.

``/viewer/tf``, ``/viewer/scene`` (protobuf, Foxglove's schemas) and
``/viewer/series`` (JSON) are sampled every ``PERIOD_NS`` of simulated time
from the recorded messages, as the live viewer samples them
(``scene.ViewState``), and written to ``viewer/viewer.mcap`` in the bag directory.
They are not written into the rosbag2 MCAP itself: ROS readers (rosbag2's
MCAP plugin, rosbags) accept only ros2msg/ros2idl schemas there, and fail on
a protobuf or JSON one.  ``metadata.yaml`` does not list ``viewer.mcap``, so
ROS tools see the bag as before; Foxglove opens ``viewer.mcap`` alone (the
shipped layout uses the viewing topics only) or together with the bag's file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from foxglove.messages import FrameTransforms, SceneUpdate
from mcap.writer import CompressionType, Writer

from delayed_arm_sim.bag import open_bag
from delayed_arm_sim.interface.topics import EFFORT_COMMAND
from delayed_arm_sim.viewer.scene import (
    SCENE_TOPIC,
    SERIES_SCHEMA,
    SERIES_TOPIC,
    TF_TOPIC,
    ArmGeometry,
    ViewState,
    viewing_messages,
)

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
