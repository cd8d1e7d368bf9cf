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

Speed: the mcap library's ``Writer.add_message`` builds a record object per
message (~5-10 us each), more than a whole compiled control step.  So the
chunk in progress is built here, as bytes (``write``: one struct pack and a
bytearray append per message; ``write_columns``: whole numpy columns of
messages at once), and each full chunk is handed to the library as one
``Chunk`` record, with its message indexes, chunk index and statistics
(``_ChunkWriter.add_chunk``); schemas, channels, metadata, the summary and the
footer are the library's own.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Mapping

import mcap
import numpy as np
import yaml
from mcap.opcode import Opcode
from mcap.records import Chunk, ChunkIndex
from mcap.writer import CompressionType, Writer

from delayed_arm_sim import __version__
from delayed_arm_sim.bag.msgdefs import DefinitionError, full_definition, type_description_hash

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9                 # rosbag2 Jazzy: QoS profiles as a YAML list
STORAGE_IDENTIFIER = "mcap"
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
#: ~0.08 s of the 5 kHz loop (about 650 bytes of records per step).
CHUNK_SIZE = 256 * 1024
#: The chunks of a bag written at once (a headless run's): the MCAP C++
#: library's default; no recording is at risk while such a bag is written.
COLUMNS_CHUNK_SIZE = 768 * 1024
#: Threads compressing the chunks of ``write_columns`` in parallel.
PACK_THREADS = 4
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


#: MCAP Message record head: opcode, record length, channel id, sequence,
#: log time (at byte 15), publish time (at 23); the message's data follows.
_HEAD = struct.Struct("<BQHIQQ")
_HEAD_SIZE = _HEAD.size                   # 31
_INDEX_HEAD = struct.Struct("<BQHI")       # MessageIndex: opcode, length, channel, records length


#: zstd level of the chunks: -3, one of zstd's fast levels: for this loop's
#: messages 40 % less CPU than level 1 (what the MCAP C++ library, rosbag2's
#: writer, calls its default), 7 % larger.
ZSTD_LEVEL = -3


def _compressor(kind: CompressionType):
    """(MCAP compression name, a function making a compress function; one per thread)."""
    if kind == CompressionType.ZSTD:
        import zstandard

        return "zstd", lambda: zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress
    if kind == CompressionType.LZ4:
        import lz4.frame

        return "lz4", lambda: lz4.frame.compress
    return "", lambda: bytes


class _ChunkWriter(Writer):
    """The mcap library's Writer, taking whole chunks built outside it.

    Schemas and channels the library puts into its chunk builder, as usual;
    ``take_registered`` hands them out, to open the next chunk built outside.
    ``add_chunk`` writes one chunk of ready records through the library's
    ``Chunk`` record, its MessageIndex records, and books the chunk index and
    statistics that ``finish`` writes into the summary.  (The library keeps that state in private attributes;
    ``test_bag_roundtrip`` reads the result with the library's and rosbags'
    readers, so a library change that breaks this fails there.)
    """

    def __init__(self, stream, compression: CompressionType):
        super().__init__(stream, compression=compression)
        self._kind, self._make_compress = _compressor(compression)
        self._compress = self._make_compress()

    def take_registered(self) -> bytes:
        """The Schema and Channel records registered since the last call."""
        return self._Writer__chunk_builder.end()

    def pack(self, records) -> tuple:
        """(records, compressed, CRC) of one chunk (any buffer); thread-safe (the
        codecs and zlib release the GIL, so chunks can be packed in parallel)."""
        return records, self._make_compress()(records), zlib.crc32(records)

    def add_chunk(self, records, channels: np.ndarray, log_times: np.ndarray,
                  offsets: np.ndarray, packed: tuple | None = None) -> None:
        """One chunk: ``records`` the concatenated Message records, and per message
        its channel id, log time and offset in ``records``, in record order
        (``packed``: what ``pack(records)`` gave, if done already)."""
        if len(channels) == 0:
            return
        stats = self._Writer__statistics
        builder = self._Writer__record_builder
        flush = self._Writer__flush
        stream = self._Writer__stream
        if packed is None:
            packed = records, self._compress(records), zlib.crc32(records)
        data, compressed, crc = packed
        start_time, end_time = int(log_times.min()), int(log_times.max())
        chunk = Chunk(compression=self._kind, data=compressed,
                      message_start_time=start_time, message_end_time=end_time,
                      uncompressed_crc=crc, uncompressed_size=len(data))
        flush()
        chunk_start = stream.tell()
        chunk.write(builder)
        chunk_length = builder.count
        flush()
        index_start = stream.tell()
        index_offsets = {}
        ids, first = np.unique(channels, return_index=True)
        for channel in ids[np.argsort(first)]:       # in order of first appearance
            mine = channels == channel
            entries = np.empty((int(mine.sum()), 2), dtype="<u8")
            entries[:, 0] = log_times[mine]
            entries[:, 1] = offsets[mine]
            body = entries.tobytes()
            index_offsets[int(channel)] = index_start + builder.count
            builder.write(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + len(body),
                                           int(channel), len(body)))
            builder.write(body)
            stats.channel_message_counts[int(channel)] += int(mine.sum())
        index_length = builder.count
        flush()
        self._Writer__chunk_indices.append(ChunkIndex(
            message_start_time=start_time, message_end_time=end_time,
            chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=index_offsets, message_index_length=index_length,
            compression=self._kind, compressed_size=len(compressed),
            uncompressed_size=len(data)))
        if stats.message_count == 0:
            stats.message_start_time = start_time
        else:
            stats.message_start_time = min(stats.message_start_time, start_time)
        stats.message_end_time = max(stats.message_end_time, end_time)
        stats.message_count += len(channels)
        stats.chunk_count += 1


class BagWriter:
    """A rosbag2 bag directory being written.

    ``add_topic`` every topic first, then ``write`` CDR bytes (one message) or
    ``write_columns`` (many, as numpy rows); ``close`` finishes the MCAP file
    and writes ``metadata.yaml``.
    """

    def __init__(self, bag_dir, chunk_size: int = CHUNK_SIZE, compression: str = "zstd",
                 background: bool = False):
        # background: compress each full chunk in a thread (the codecs and zlib
        # release the GIL), so a live recorder's callback only appends; the
        # chunks are still written in order, by the caller's thread
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="bag-pack") if background else None
        self._packing: deque = deque()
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
        self._mcap = _ChunkWriter(self._stream, kinds[compression])
        self._mcap.start(PROFILE, f"delayed_arm_sim {__version__}; mcap-python {mcap.__version__}")
        self.chunk_size = chunk_size
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: list[dict] = []          # rosbag2 topic_metadata, in add order
        self._counts: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        # the chunk in progress: Message records, and per message channel, log time, offset
        self._chunk = bytearray()
        self._chunk_channels: list[int] = []
        self._chunk_times: list[int] = []
        self._chunk_offsets: list[int] = []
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
        type_hash = type_description_hash(type_name)
        self._channels[topic] = self._mcap.register_channel(
            topic, MESSAGE_ENCODING, schema_id,
            {"offered_qos_profiles": _dump(profiles).rstrip("\n"),
             "topic_type_hash": type_hash})
        # schema and channel open the next chunk, as the library writes them
        self._chunk += self._mcap.take_registered()
        self._topics.append({
            "name": topic,
            "type": type_name,
            "serialization_format": MESSAGE_ENCODING,
            "offered_qos_profiles": profiles,
            "type_description_hash": type_hash,
        })
        self._counts[topic] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message; log time in integer nanoseconds."""
        channel = self._channels[topic]
        chunk = self._chunk
        self._chunk_offsets.append(len(chunk))
        self._chunk_channels.append(channel)
        self._chunk_times.append(log_time_ns)
        chunk += _HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel, 0, log_time_ns,
                            log_time_ns if publish_time_ns is None else publish_time_ns)
        chunk += data
        self._counts[topic] += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        if self._end_ns is None or log_time_ns > self._end_ns:
            self._end_ns = log_time_ns
        if len(chunk) > self.chunk_size:
            self.flush_chunk()

    def flush_chunk(self) -> None:
        """Write the chunk in progress (if it holds messages) to the file now."""
        if not self._chunk_channels:
            return
        chunk, channels, times, offsets = (self._chunk, self._chunk_channels,
                                           self._chunk_times, self._chunk_offsets)
        self._chunk, self._chunk_channels, self._chunk_times, self._chunk_offsets = (
            bytearray(), [], [], [])
        channels, times, offsets = (np.asarray(channels, dtype=np.int64),
                                    np.asarray(times, dtype=np.int64),
                                    np.asarray(offsets, dtype=np.int64))
        if self._pool is None:
            self._mcap.add_chunk(chunk, channels, times, offsets)
            return
        self._packing.append((self._pool.submit(self._mcap.pack, chunk), channels, times,
                              offsets))
        # write what is packed; never more than two chunks in flight
        while self._packing and (self._packing[0][0].done() or len(self._packing) > 2):
            self._add_packed(self._packing.popleft())

    def _write_packed(self) -> None:
        """Write every chunk still being packed, in order (before anything else
        goes into the file)."""
        while self._packing:
            self._add_packed(self._packing.popleft())

    def write_columns(self, columns) -> None:
        """Many messages at once, merged into one write order.

        ``columns``: (topic, log_times (N,) int64, payloads (N, L) uint8 or a
        structured array of N rows, keys (N,)): each column's messages, all of
        one length, and the key that orders them among all columns' messages
        (ties: the column listed first, then row order).  Every record is
        copied once, by the compiled ``gather``, into its chunk's buffer, in
        that order; a chunk ends with the message that takes it past
        ``chunk_size`` (the library's rule); chunks are compressed in threads.  The chunk in progress is written first.
        """
        from delayed_arm_sim.bag.gather import gather

        self.flush_chunk()
        self._write_packed()
        prefix = bytes(self._chunk)               # schemas and channels not yet written
        self._chunk = bytearray()
        parts = []
        for topic, log_times, payloads, keys in columns:
            log_times = np.asarray(log_times, dtype=np.int64)
            if len(log_times):
                rows = np.ascontiguousarray(payloads).view(np.uint8).reshape(len(log_times), -1)
                parts.append((topic, log_times, rows, np.asarray(keys, dtype=np.int64)))
        if not parts:
            self._chunk = bytearray(prefix)
            return
        column_of = np.concatenate([np.full(len(p[1]), c) for c, p in enumerate(parts)])
        order = np.argsort(np.concatenate([p[3] for p in parts]), kind="stable")
        column_of = column_of[order]
        sizes = np.array([_HEAD_SIZE + p[2].shape[1] for p in parts], dtype=np.int64)[column_of]
        ends = len(prefix) + np.cumsum(sizes)
        starts = ends - sizes
        at = np.empty_like(starts)
        at[order] = starts                        # each message's place, in column order
        places = np.split(at, np.cumsum([len(p[1]) for p in parts])[:-1])
        channels = np.array([self._channels[p[0]] for p in parts], dtype=np.int64)[column_of]
        times = np.concatenate([p[1] for p in parts])[order]

        def chunk(done: int, end: int) -> np.ndarray:
            """The records of bytes done .. end of the write order (each column's
            messages there are consecutive rows: its keys do not decrease)."""
            out = np.empty(end - done, dtype=np.uint8)
            if done == 0:
                out[:len(prefix)] = np.frombuffer(prefix, dtype=np.uint8)
            for (topic, log_times, rows, _), place in zip(parts, places):
                lo, hi = np.searchsorted(place, (done, end))
                if hi > lo:
                    gather(out, place[lo:hi] - done, rows[lo:hi], self._channels[topic],
                           log_times[lo:hi])
            return out

        total, begin, done = len(order), 0, 0
        workers = min(PACK_THREADS, os.cpu_count() or 1)
        pending: deque = deque()         # chunks being compressed, written in order
        with ThreadPoolExecutor(workers) as pool:
            try:
                while begin < total:
                    stop = min(int(np.searchsorted(ends, done + self.chunk_size,
                                                   side="right")) + 1, total)
                    end = int(ends[stop - 1])
                    pending.append((pool.submit(self._mcap.pack, chunk(done, end)),
                                    channels[begin:stop], times[begin:stop],
                                    starts[begin:stop] - done))
                    if len(pending) > 2 * workers:
                        self._add_packed(pending.popleft())
                    begin, done = stop, end
                while pending:
                    self._add_packed(pending.popleft())
            finally:
                for future, *_ in pending:
                    future.cancel()
        for topic, log_times, _, _ in parts:
            self._counts[topic] += len(log_times)
            lo, hi = int(log_times.min()), int(log_times.max())
            self._start_ns = lo if self._start_ns is None else min(self._start_ns, lo)
            self._end_ns = hi if self._end_ns is None else max(self._end_ns, hi)

    def _add_packed(self, item) -> None:
        future, channels, times, offsets = item
        packed = future.result()
        self._mcap.add_chunk(packed[0], channels, times, offsets, packed=packed)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """An MCAP metadata record (string keys and values), written at once."""
        self._write_packed()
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
            self.flush_chunk()
            self._write_packed()
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(info)})
            self._mcap.finish()
            self._stream.close()
            (self.path / "metadata.yaml").write_text(
                _dump({"rosbag2_bagfile_information": info}), encoding="utf-8")
        except OSError as err:
            gone = "" if self.path.is_dir() else " (its directory was removed or renamed)"
            raise BagWriteError(f"cannot finish bag {self.path}: {err.strerror or err}{gone}"
                                ) from None
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
