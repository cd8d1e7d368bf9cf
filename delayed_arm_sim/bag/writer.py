"""Writing a rosbag2 (Jazzy) bag: one MCAP file plus ``metadata.yaml``.

The MCAP file follows rosbag2_storage_mcap: profile ``ros2``, one schema per
type (encoding ``ros2msg``, the full definition of ``msgdefs``), one channel per
topic (message encoding ``cdr``, channel metadata ``offered_qos_profiles`` and
``topic_type_hash``), and at close a metadata record ``rosbag2`` holding the
serialized bag metadata.  ``metadata.yaml`` is rosbag2's version 9 (Jazzy)
layout, so ``ros2 bag info``/``play`` and independent readers take the bag.

Messages go into zstd-compressed chunks of ``CHUNK_SIZE`` bytes, each written
to the file as soon as it is full: a killed recorder loses at most the chunk in
progress (well under 0.1 s of a 5 kHz loop), and ``reader`` recovers the rest.
No ROS import: QoS arrives as a mapping or an object with rclpy's attribute
names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import mcap
import yaml
from mcap.writer import CompressionType, Writer

from delayed_arm_sim import __version__
from delayed_arm_sim.bag.msgdefs import DefinitionError, full_definition

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9                 # rosbag2 Jazzy: QoS profiles as a YAML list
STORAGE_IDENTIFIER = "mcap"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
#: ~0.08 s of the 5 kHz loop (about 650 bytes of records per step).
CHUNK_SIZE = 256 * 1024
#: What rmw reports for an unset (infinite) duration: RMW_DURATION_INFINITE.
DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}

_DEFAULT_QOS = {
    "history": "keep_last",
    "depth": 10,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": DURATION_INFINITE,
    "lifespan": DURATION_INFINITE,
    "liveliness": "automatic",
    "liveliness_lease_duration": DURATION_INFINITE,
    "avoid_ros_namespace_conventions": False,
}


class BagWriteError(OSError):
    """The bag cannot be written; the text is one line naming the path."""


class _Dumper(yaml.SafeDumper):
    """YAML as yaml-cpp writes it for rosbag2: block style, nulls as ``~``."""


_Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~"))


def _dump(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False)


def _duration(value) -> dict:
    if isinstance(value, Mapping):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = int(getattr(value, "nanoseconds", value))
    if ns <= 0:               # rmw's "unspecified": the DDS default, infinite
        return dict(DURATION_INFINITE)
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _policy(value) -> str:
    if isinstance(value, str):
        return value.lower()
    return value.name.lower()          # rclpy's HistoryPolicy.KEEP_LAST etc.


def qos_profile_dict(qos=None) -> dict:
    """One entry of rosbag2's ``offered_qos_profiles`` (version 9).

    ``qos`` is None (rosbag2's default offer), a mapping of some of the keys, or
    an ``rclpy.qos.QoSProfile``.
    """
    result = {key: (dict(v) if isinstance(v, dict) else v) for key, v in _DEFAULT_QOS.items()}
    if qos is None:
        return result
    if isinstance(qos, Mapping):
        items = dict(qos)
    else:
        items = {key: getattr(qos, key) for key in _DEFAULT_QOS if hasattr(qos, key)}
    for key, value in items.items():
        if key not in result:
            raise ValueError(f"unknown QoS key {key!r}")
        if key in ("history", "reliability", "durability", "liveliness"):
            result[key] = _policy(value)
        elif key in ("deadline", "lifespan", "liveliness_lease_duration"):
            result[key] = _duration(value)
        elif key == "depth":
            result[key] = int(value)
        else:
            result[key] = bool(value)
    return result


class BagWriter:
    """A rosbag2 bag directory being written.

    ``add_topic`` every topic first, then ``write`` CDR bytes; ``close``
    finishes the MCAP file and writes ``metadata.yaml``.
    """

    def __init__(self, bag_dir, chunk_size: int = CHUNK_SIZE, compression: str = "zstd"):
        self.path = Path(bag_dir)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriteError(f"bag output {self.path} exists and is not an empty directory")
        name = self.path.resolve().name or "bag"
        self.file_name = f"{name}_0.mcap"
        self.mcap_path = self.path / self.file_name
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._stream = open(self.mcap_path, "wb")
        except OSError as err:
            raise BagWriteError(
                f"cannot write bag {self.path}: {err.strerror or err}") from None
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                 "none": CompressionType.NONE}
        self._mcap = Writer(self._stream, chunk_size=chunk_size, compression=kinds[compression])
        self._mcap.start(PROFILE, f"delayed_arm_sim {__version__}; mcap-python {mcap.__version__}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: list[dict] = []          # rosbag2 topic_metadata, in add order
        self._counts: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._add_message = self._mcap.add_message
        self.closed = False

    # --- topics and messages -------------------------------------------------

    def add_topic(self, topic: str, type_name: str, qos=None) -> None:
        """Declare ``topic`` of ROS type ``type_name`` (e.g. sensor_msgs/msg/JointState)."""
        if topic in self._channels:
            raise ValueError(f"topic {topic} added twice")
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            try:
                text = full_definition(type_name)
            except DefinitionError as err:
                raise BagWriteError(str(err)) from None
            schema_id = self._mcap.register_schema(
                type_name, SCHEMA_ENCODING, text.encode("utf-8"))
            self._schemas[type_name] = schema_id
        profiles = [qos_profile_dict(qos)]
        self._channels[topic] = self._mcap.register_channel(
            topic, MESSAGE_ENCODING, schema_id,
            {"offered_qos_profiles": _dump(profiles).rstrip("\n"), "topic_type_hash": ""})
        self._topics.append({
            "name": topic,
            "type": type_name,
            "serialization_format": MESSAGE_ENCODING,
            "offered_qos_profiles": profiles,
            "type_description_hash": "",
        })
        self._counts[topic] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message; log time in integer nanoseconds."""
        channel = self._channels[topic]
        self._add_message(channel, log_time_ns, data,
                          log_time_ns if publish_time_ns is None else publish_time_ns)
        self._counts[topic] += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (string keys and values), written at once."""
        self._mcap.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    # --- closing -------------------------------------------------------------

    def bag_metadata(self) -> dict:
        """rosbag2's BagMetadata (version 9) for what has been written."""
        start = self._start_ns or 0
        duration = 0 if self._start_ns is None else self._end_ns - self._start_ns
        count = self.message_count
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_IDENTIFIER,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": topic, "message_count": self._counts[topic["name"]]}
                for topic in self._topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{
                "path": self.file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml``; a second call does nothing."""
        if self.closed:
            return
        self.closed = True
        info = self.bag_metadata()
        try:
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(info)})
            self._mcap.finish()
            self._stream.close()
            (self.path / "metadata.yaml").write_text(
                _dump({"rosbag2_bagfile_information": info}), encoding="utf-8")
        except OSError as err:
            raise BagWriteError(f"cannot finish bag {self.path}: {err.strerror or err}") from None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
