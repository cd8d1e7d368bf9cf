"""``run --viewer-topics``: the viewing topics written into a finished bag.

The bag's MCAP file is copied record by record (schemas, channels, messages in
log-time order, metadata, with the same chunking) into a new file that also
holds ``/viewer/tf``, ``/viewer/scene`` and ``/viewer/series`` (protobuf and
JSON, Foxglove's schemas) sampled every ``PERIOD_NS`` of simulated time, and
the new file replaces the old one.  The samples are taken from the recorded
messages as the live viewer takes them (``scene.ViewState``), at a fixed
simulated rate, so a bag's viewing topics are reproducible.  ``metadata.yaml``
is left as it is: rosbag2's tools keep seeing the loop topics only.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from foxglove.messages import FrameTransforms, SceneUpdate
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from delayed_arm_sim.bag import CONFIG_METADATA, open_bag
from delayed_arm_sim.bag.writer import CHUNK_SIZE, PROFILE
from delayed_arm_sim.viewer.scene import (
    EFFORT_COMMAND,
    SCENE_TOPIC,
    SERIES_SCHEMA,
    SERIES_TOPIC,
    TF_TOPIC,
    VIEWER_TOPICS,
    ArmGeometry,
    ViewState,
    frame_transforms,
    scene_update,
    series,
)

#: 50 samples per simulated second.
PERIOD_NS = 20_000_000


def add_viewer_topics(bag_dir, period_ns: int = PERIOD_NS) -> int:
    """Rewrite the bag's MCAP with the viewing topics; returns the samples added."""
    bag = open_bag(bag_dir)
    if any(t in bag.topics for t in VIEWER_TOPICS):
        return 0
    text = bag.metadata.get(CONFIG_METADATA, {}).get("text")
    geometry = ArmGeometry.from_config_text(text) if text else ArmGeometry.paper()
    source = Path(bag.mcap_path)
    target = source.with_name(source.name + ".viewer.tmp")
    state = ViewState(geometry)
    added = 0
    try:
        with open(source, "rb") as src, open(target, "wb") as dst:
            reader = make_reader(src)
            writer = Writer(dst, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
            writer.start(profile=PROFILE, library=reader.get_header().library)
            summary = reader.get_summary()
            schema_ids, channel_ids = {}, {}
            for sid, schema in sorted(summary.schemas.items()):
                schema_ids[sid] = writer.register_schema(schema.name, schema.encoding,
                                                         schema.data)
            for cid, channel in sorted(summary.channels.items()):
                channel_ids[cid] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_ids[channel.schema_id],
                    dict(channel.metadata))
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
            for _, channel, message in reader.iter_messages(log_time_order=True):
                writer.add_message(channel_ids[channel.id], message.log_time, message.data,
                                   message.publish_time, message.sequence)
                state.update(channel.topic, message.data, message.log_time)
                # on the command of t_k: the sample of t_k and the u answering it
                if channel.topic == EFFORT_COMMAND and message.log_time >= next_ns:
                    sample = state.sample()
                    if sample is None or sample.t_ns != message.log_time:
                        continue
                    t = sample.t_ns
                    writer.add_message(own[TF_TOPIC], t,
                                       frame_transforms(sample, geometry).encode(), t)
                    writer.add_message(own[SCENE_TOPIC], t,
                                       scene_update(sample, geometry).encode(), t)
                    writer.add_message(own[SERIES_TOPIC], t,
                                       json.dumps(series(sample)).encode(), t)
                    added += 1
                    next_ns = t + period_ns
            for record in reader.iter_metadata():
                writer.add_metadata(record.name, dict(record.metadata))
            writer.finish()
        os.replace(target, source)
    finally:
        if target.exists():
            target.unlink()
    return added
