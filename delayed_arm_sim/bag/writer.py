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


#: zstd level of the chunks: 1, what the MCAP C++ library (rosbag2's writer) calls
#: its default level; about twice as fast as the Python library's 3, ~3 % larger.
ZSTD_LEVEL = 1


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
        """(records, compressed, CRC) of one chunk; thread-safe (the codecs and
        zlib release the GIL, so chunks can be packed in parallel)."""
        data = bytes(records)
        return data, self._make_compress()(data), zlib.crc32(data)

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
            data = bytes(records)
            packed = data, self._compress(data), zlib.crc32(data)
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


def message_records(channel_id: int, log_times, payloads: np.ndarray,
                    publish_times=None) -> np.ndarray:
    """(N, 31 + L) uint8: an MCAP Message record per row of ``payloads`` (N, L) uint8."""
    n, length = payloads.shape
    out = np.empty((n, _HEAD_SIZE + length), dtype=np.uint8)
    head = _HEAD.pack(Opcode.MESSAGE, 22 + length, channel_id, 0, 0, 0)
    out[:, :_HEAD_SIZE] = np.frombuffer(head * n, dtype=np.uint8).reshape(n, _HEAD_SIZE)
    log = np.ascontiguousarray(log_times, dtype="<u8").view(np.uint8).reshape(n, 8)
    out[:, 15:23] = log
    out[:, 23:31] = (log if publish_times is None else
                     np.ascontiguousarray(publish_times, dtype="<u8").view(np.uint8).reshape(n, 8))
    out[:, _HEAD_SIZE:] = payloads
    return out


def _pieces(records, column_of, row_of, block):
    """The write-ordered records as byte pieces, and the index of each piece's
    last message.

    ``records[c]`` (n_c, L_c) uint8; message i is row ``row_of[i]`` of column
    ``column_of[i]``.  Without ``block`` a piece per message; with it, one
    piece per block, the blocks of one column sequence built together.
    """
    n = len(column_of)
    if block is None:
        blobs = [r.tobytes() for r in records]
        sizes = [r.shape[1] for r in records]
        pieces = [blobs[c][r * sizes[c]:(r + 1) * sizes[c]]
                  for c, r in zip(column_of.tolist(), row_of.tolist())]
        return pieces, np.arange(n, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, block[1:] != block[:-1]])
    counts = np.diff(np.r_[starts, n])
    position = np.arange(n, dtype=np.int64) - np.repeat(starts, counts)
    # a hash of each block's column sequence; groups are then checked exactly
    weights = np.power(np.int64(1_000_003), np.arange(counts.max(), dtype=np.int64))
    signature = np.add.reduceat((column_of + 1) * weights[position], starts)
    pieces = [None] * len(starts)
    for length in np.unique(counts):
        of_length = np.flatnonzero(counts == length)
        for sig in np.unique(signature[of_length]):
            group = of_length[signature[of_length] == sig]
            index = starts[group][:, None] + np.arange(length)      # (blocks, messages)
            cols = column_of[index]
            same = (cols == cols[0]).all(axis=1)
            rest = group[~same]
            group, index = group[same], index[same]
            _assemble(records, cols[0], row_of[index], group, pieces)
            for b in rest:                                        # a hash collision: alone
                at = starts[b] + np.arange(length)
                _assemble(records, column_of[at], row_of[at][None, :], np.array([b]), pieces)
    return pieces, np.r_[starts[1:], n] - 1


def _assemble(records, sequence, rows, group, pieces):
    """Blocks ``group`` (all of column sequence ``sequence``; ``rows`` (blocks, messages))
    as one array, then one bytes piece per block."""
    widths = [records[c].shape[1] for c in sequence.tolist()]
    table = np.empty((len(group), sum(widths)), dtype=np.uint8)
    at = 0
    for j, (c, width) in enumerate(zip(sequence.tolist(), widths)):
        table[:, at:at + width] = _rows(records[c], rows[:, j])
        at += width
    blob = memoryview(table.tobytes())
    width = table.shape[1]
    for i, b in enumerate(group.tolist()):
        pieces[b] = blob[i * width:(i + 1) * width]


def _rows(array: np.ndarray, index: np.ndarray) -> np.ndarray:
    """array[index], as a strided view when the index is an arithmetic progression."""
    if len(index) > 1:
        step = int(index[1] - index[0])
        if step > 0 and np.array_equal(index, index[0] + step * np.arange(len(index))):
            return array[int(index[0])::step][:len(index)]
    return array[index]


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

    def write_columns(self, columns, blocks=None) -> None:
        """Many messages at once, merged into one write order.

        ``columns``: (topic, log_times (N,) int64, payloads (N, L) uint8 or a
        structured array of N rows, keys (N,)): each column's messages, all of
        one length, and the key that orders them among all columns' messages
        (ties: the column listed first, then row order).  ``blocks`` (one
        array per column, or None), a non-decreasing function of the key:
        messages of one block stay together, and blocks of the same sequence
        of columns are assembled by numpy at once (e.g. a block per period of
        a periodic schedule), the rest one message at a time.  The chunk in
        progress is written first.
        """
        self.flush_chunk()
        self._write_packed()
        prefix = bytes(self._chunk)               # schemas and channels not yet written
        self._chunk = bytearray()
        parts, keys, block_ids = [], [], []
        for c, (topic, log_times, payloads, order_keys) in enumerate(columns):
            log_times = np.asarray(log_times, dtype=np.int64)
            if len(log_times) == 0:
                continue
            rows = np.ascontiguousarray(payloads).view(np.uint8).reshape(len(log_times), -1)
            records = message_records(self._channels[topic], log_times, rows)
            parts.append((topic, log_times, records))
            keys.append(np.asarray(order_keys, dtype=np.int64))
            block_ids.append(np.arange(len(log_times), dtype=np.int64) if blocks is None
                             else np.asarray(blocks[c], dtype=np.int64))
        if not parts:
            self._chunk = bytearray(prefix)
            return
        column_of = np.concatenate([np.full(len(p[1]), c, dtype=np.int64)
                                    for c, p in enumerate(parts)])
        row_of = np.concatenate([np.arange(len(p[1]), dtype=np.int64) for p in parts])
        order = np.argsort(np.concatenate(keys), kind="stable")
        column_of, row_of = column_of[order], row_of[order]
        block = np.concatenate(block_ids)[order] if blocks is not None else None
        sizes = np.array([p[2].shape[1] for p in parts], dtype=np.int64)
        lengths = sizes[column_of]
        ends = np.cumsum(lengths)
        channels = np.array([self._channels[p[0]] for p in parts], dtype=np.int64)[column_of]
        times = np.concatenate([p[1] for p in parts])[order]
        pieces, piece_last = _pieces([p[2] for p in parts], column_of, row_of, block)
        piece_ends = ends[piece_last]
        total, first_piece, begin, done = len(pieces), 0, 0, 0
        workers = min(PACK_THREADS, os.cpu_count() or 1)
        pending: deque = deque()         # chunks being compressed, written in order
        with ThreadPoolExecutor(workers) as pool:
            try:
                while first_piece < total:
                    # the library's rule: a chunk ends with the piece that takes it
                    # past chunk_size
                    last = int(np.searchsorted(piece_ends, done + self.chunk_size,
                                               side="right"))
                    stop_piece = min(last + 1, total)
                    stop = int(piece_last[stop_piece - 1]) + 1
                    offsets = ends[begin:stop] - lengths[begin:stop] - done + len(prefix)
                    records = prefix + b"".join(pieces[first_piece:stop_piece])
                    prefix = b""
                    pending.append((pool.submit(self._mcap.pack, records), channels[begin:stop],
                                    times[begin:stop], offsets))
                    if len(pending) > 2 * workers:
                        self._add_packed(pending.popleft())
                    done = int(ends[stop - 1])
                    begin, first_piece = stop, stop_piece
                while pending:
                    self._add_packed(pending.popleft())
            finally:
                for future, *_ in pending:
                    future.cancel()
        for topic, log_times, _ in parts:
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
