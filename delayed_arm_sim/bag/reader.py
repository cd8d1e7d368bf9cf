"""Reading a rosbag2 MCAP bag back, finished, cut short or damaged.

``open_bag`` finds the MCAP file (through ``metadata.yaml`` when there is one),
and reads a finished file through its summary (the mcap library's
``SeekingReader``).  A file without the closing footer (a recorder killed
mid-run) is read record by record with the library's ``StreamReader``:
everything in complete chunks is recovered, and the bag says so
(``truncated``, ``note``).  Without ``recover=True`` such a bag raises
``BagError`` carrying the count.  A chunk that does not decompress or fails
its CRC (the library's ``get_chunk_data_stream``) is, with ``recover=True``,
skipped alone: every other chunk is read (``damaged`` lists the lost ones);
without it, reading it raises ``BagError``.

Messages come in log-time order (ties in file order), as ``BagMessage``
tuples of raw CDR bytes.  What stays ours, for speed: the Message records of
a decompressed chunk are sliced out with ``struct`` and merged across chunks
with a heap, 2-5x faster than the library's ``iter_messages(log_time_order=True)``
on a 240,000-message bag (measured on this project's machine).  No ROS import.
"""

from __future__ import annotations

import heapq
import io
import struct
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple

import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.data_stream import ReadDataStream
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from delayed_arm_sim.core.timebase import ns_to_seconds

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")        # channel, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<QQQI")          # start, end, uncompressed size, crc


class BagError(ValueError):
    """A bag that cannot be read (as asked); the text is one line.

    For a truncated file, ``recovered`` is the number of messages that complete
    chunks hold and ``end_time_ns`` the last of their log times.
    """

    def __init__(self, text: str, recovered: int | None = None,
                 end_time_ns: int | None = None):
        super().__init__(text)
        self.recovered = recovered
        self.end_time_ns = end_time_ns


class BagMessage(NamedTuple):
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


def _decompress(chunk: Chunk) -> bytes:
    """A chunk's records (the library's decompression and CRC check); McapError if
    they cannot be had intact."""
    try:
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(length)
    except McapError:
        raise
    except Exception as err:          # the codecs' own errors, CRCValidationError
        raise McapError(f"chunk does not decompress intact: {err}") from None
    if len(data) != chunk.uncompressed_size:
        raise McapError("chunk size mismatch")
    return data


def _record(cls, body: bytes):
    return cls.read(ReadDataStream(io.BytesIO(body)))


class _ChunkContent(NamedTuple):
    schemas: list
    channels: list
    messages: list          # (log_time, index, channel_id, data)


def _parse_records(buf: bytes) -> _ChunkContent:
    """Schemas, channels and messages in a decompressed chunk."""
    schemas, channels, messages = [], [], []
    offset, end, index = 0, len(buf), 0
    head, msg_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
    while offset < end:
        opcode, length = head(buf, offset)
        body_start = offset + 9
        offset = body_start + length
        if offset > end:
            raise McapError("record runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:
            channel_id, _seq, log_time, _pub = msg_head(buf, body_start)
            messages.append((log_time, index, channel_id, buf[body_start + 22:offset]))
            index += 1
        elif opcode == Opcode.SCHEMA:
            schemas.append(_record(Schema, buf[body_start:offset]))
        elif opcode == Opcode.CHANNEL:
            channels.append(_record(Channel, buf[body_start:offset]))
    return _ChunkContent(schemas, channels, messages)


class _Scan(NamedTuple):
    schemas: dict
    channels: dict
    messages: list          # (log_time, chunk_no, index, channel_id, data), sorted
    metadata: dict
    complete: bool
    damaged: list           # chunks skipped: (file offset or None, reason)


_BROKEN = (McapError, ValueError, struct.error, IndexError, EOFError)


def _scan(path: Path) -> _Scan:
    """Read the file front to back (the library's StreamReader), keeping all that
    complete records hold; a damaged chunk is skipped, a cut record ends the scan."""
    schemas, channels, metadata, messages, damaged = {}, {}, {}, [], []
    complete = False
    with open(path, "rb") as stream:
        records = StreamReader(stream, emit_chunks=True).records
        chunk_no = 0
        while True:
            try:
                record = next(records)
            except StopIteration:
                complete = True                # footer and closing magic read
                break
            except _BROKEN:
                break                          # a cut or damaged record ends what can be kept
            if isinstance(record, Chunk):
                try:
                    content = _parse_records(_decompress(record))
                except _BROKEN as err:
                    damaged.append((None, str(err)))
                    continue
                for schema in content.schemas:
                    schemas[schema.id] = schema
                for channel in content.channels:
                    channels[channel.id] = channel
                messages.extend((t, chunk_no, i, c, d) for t, i, c, d in content.messages)
                chunk_no += 1
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                messages.append((record.log_time, chunk_no, 0, record.channel_id, record.data))
                chunk_no += 1
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Footer):
                pass
    messages.sort(key=lambda m: (m[0], m[1], m[2]))
    return _Scan(schemas, channels, messages, metadata, complete, damaged)


def _damaged_chunks(path: Path, summary) -> list:
    """The file offsets of the chunks of a finished file that cannot be read
    (each read and dropped in turn: nothing is kept)."""
    damaged = []
    with open(path, "rb") as stream:
        for index in summary.chunk_indexes:
            try:
                _read_chunk(stream, index.chunk_start_offset)
            except _BROKEN:
                damaged.append(index.chunk_start_offset)
    return damaged


def _from_chunk_indexes(path: Path, summary) -> _Scan:
    """Every intact chunk of a finished file, through its chunk index; the
    damaged ones listed."""
    messages, damaged = [], []
    schemas, channels = dict(summary.schemas), dict(summary.channels)
    indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    with open(path, "rb") as stream:
        for chunk_no, index in enumerate(indexes):
            try:
                content = _read_chunk(stream, index.chunk_start_offset)
            except _BROKEN as err:
                damaged.append((index.chunk_start_offset, str(err)))
                continue
            for schema in content.schemas:
                schemas.setdefault(schema.id, schema)
            for channel in content.channels:
                channels.setdefault(channel.id, channel)
            messages.extend((t, chunk_no, i, c, d) for t, i, c, d in content.messages)
    messages.sort(key=lambda m: (m[0], m[1], m[2]))
    return _Scan(schemas, channels, messages, {}, True, damaged)


def _read_chunk(stream, offset: int) -> _ChunkContent:
    stream.seek(offset)
    opcode, length = _RECORD_HEAD.unpack(stream.read(9))
    if opcode != Opcode.CHUNK:
        raise McapError(f"no chunk record at byte {offset}")
    return _parse_records(_decompress(_record(Chunk, stream.read(length))))


def _find_mcap(path: Path) -> Path:
    """The MCAP file of a bag directory (or the file itself)."""
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    if path.is_file():
        return path
    info_file = path / "metadata.yaml"
    if info_file.is_file():
        try:
            info = yaml.safe_load(info_file.read_text(encoding="utf-8"))
            info = info["rosbag2_bagfile_information"]
            storage = info.get("storage_identifier", "")
            files = list(info["relative_file_paths"])
        except (yaml.YAMLError, OSError, UnicodeDecodeError, KeyError, TypeError,
                AttributeError) as err:
            reason = type(err).__name__ if not str(err) else str(err).splitlines()[0]
            raise BagError(f"{info_file}: not a rosbag2 metadata file ({reason})") from None
        if storage != "mcap":
            raise BagError(f"{info_file}: storage {storage!r} is not supported (only mcap)")
        if len(files) != 1:
            raise BagError(f"{info_file}: lists {len(files)} files, expected exactly one")
        mcap_path = path / Path(files[0]).name
        if not mcap_path.is_file():
            raise BagError(f"{info_file}: listed file {mcap_path.name} is missing")
        return mcap_path
    found = sorted(path.glob("*.mcap"))
    if not found:
        raise BagError(f"bag {path} has no metadata.yaml and no .mcap file")
    if len(found) > 1:
        raise BagError(f"bag {path} has no metadata.yaml and {len(found)} .mcap files")
    return found[0]


class Bag:
    """An opened bag: topics, counts, times, MCAP metadata and its messages.

    Attributes: ``path``, ``mcap_path``; ``topics`` {topic: (type, count)} in
    channel order; ``message_count``, ``start_time_ns``, ``end_time_ns``;
    ``metadata`` {MCAP metadata name: {key: value}}; ``truncated``, and for a
    truncated file ``recovered`` (messages kept) and ``note`` ("truncated:
    recovered N messages up to t=X s"), else None.
    """

    def __init__(self, path, recover: bool = False):
        self.path = Path(path)
        self.mcap_path = _find_mcap(self.path)
        try:
            with open(self.mcap_path, "rb") as stream:
                head = stream.read(len(MAGIC))
                stream.seek(0, io.SEEK_END)
                size = stream.tell()
                tail = b""
                if size >= 2 * len(MAGIC):
                    stream.seek(-len(MAGIC), io.SEEK_END)
                    tail = stream.read(len(MAGIC))
        except OSError as err:
            raise BagError(f"cannot read {self.mcap_path}: {err.strerror or err}") from None
        if size == 0:
            raise BagError(f"{self.mcap_path} is empty")
        if head != MAGIC:
            raise BagError(f"{self.mcap_path} is not an MCAP file")
        self._scan: _Scan | None = None
        self._summary = None
        self.damaged: list = []
        if tail == MAGIC:
            self._open_summary()
        if self._summary is not None and recover and _damaged_chunks(self.mcap_path,
                                                                     self._summary):
            # a damaged chunk is known (and skipped) before the first message is
            # handed out; an intact bag streams from its index as without recover
            self._scan = _from_chunk_indexes(self.mcap_path, self._summary)._replace(
                metadata=self.metadata)
            self._summary = None
        elif self._summary is None:
            self._scan = _scan(self.mcap_path)
        if self._scan is not None:
            self.damaged = list(self._scan.damaged)
            if not self._scan.complete or self.damaged:
                self._check_recovered(recover)
        self._describe()

    # --- opening -------------------------------------------------------------

    def _open_summary(self) -> None:
        try:
            with open(self.mcap_path, "rb") as stream:
                reader = SeekingReader(stream)
                summary = reader.get_summary()
                if summary is None or summary.statistics is None or not summary.chunk_indexes:
                    return                       # no index: the scan reads it
                self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            self._summary = summary
        except (McapError, struct.error, ValueError, OSError, EOFError):
            self._summary = None

    def _check_recovered(self, recover: bool) -> None:
        messages = self._scan.messages
        self.recovered = len(messages)
        end_ns = messages[-1][0] if messages else None
        when = f"up to t={ns_to_seconds(end_ns):.3f} s" if messages else "(no complete chunk)"
        what = "truncated" if not self._scan.complete else "damaged"
        self.note = f"{what}: recovered {len(messages)} messages {when}"
        if self.damaged:
            where = [f"byte {offset}" for offset, _ in self.damaged if offset is not None]
            self.note += (f"; {len(self.damaged)} damaged chunk"
                          f"{'s' if len(self.damaged) > 1 else ''} skipped"
                          + (f" (at {', '.join(where[:3])}{', ...' if len(where) > 3 else ''})"
                             if where else ""))
        if not recover:
            raise BagError(f"{self.mcap_path}: {self.note}",
                           recovered=len(messages), end_time_ns=end_ns)

    def _describe(self) -> None:
        if self._summary is not None:
            summary = self._summary
            schemas, channels = summary.schemas, summary.channels
            counts = summary.statistics.channel_message_counts
            self.message_count = summary.statistics.message_count
            self.start_time_ns = summary.statistics.message_start_time
            self.end_time_ns = summary.statistics.message_end_time
            self.truncated = False
            self.note = None
            self.recovered = None
        else:
            scan = self._scan
            schemas, channels, self.metadata = scan.schemas, scan.channels, scan.metadata
            counts = {}
            for message in scan.messages:
                counts[message[3]] = counts.get(message[3], 0) + 1
            self.message_count = len(scan.messages)
            self.start_time_ns = scan.messages[0][0] if scan.messages else 0
            self.end_time_ns = scan.messages[-1][0] if scan.messages else 0
            self.truncated = not scan.complete
            if not self.truncated and not self.damaged:
                self.note = None
                self.recovered = None
        self._channel_info = {}
        for channel_id, channel in channels.items():
            schema = schemas.get(channel.schema_id)
            type_name = schema.name if schema is not None else ""
            self._channel_info[channel_id] = (channel.topic, type_name)
        self.topics = {topic: (type_name, counts.get(cid, 0))
                       for cid, (topic, type_name) in sorted(self._channel_info.items())}

    # --- messages ------------------------------------------------------------

    def _select(self, topics: Iterable[str] | None) -> set[int] | None:
        if topics is None:
            return None
        wanted = list(topics)
        for topic in wanted:
            if topic not in self.topics:
                raise BagError(f"topic {topic} is not in bag {self.path}")
        return {cid for cid, (topic, _) in self._channel_info.items() if topic in wanted}

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """All messages (of ``topics``) in log-time order."""
        selected = self._select(topics)
        info = self._channel_info
        if self._scan is not None:
            return (BagMessage(*info[c], t, d) for t, _, _, c, d in self._scan.messages
                    if (selected is None or c in selected) and c in info)
        return self._indexed_messages(selected)

    def _indexed_messages(self, selected: set[int] | None) -> Iterator[BagMessage]:
        info = self._channel_info
        indexes = sorted(self._summary.chunk_indexes,
                         key=lambda c: (c.message_start_time, c.chunk_start_offset))
        if selected is not None:
            indexes = [c for c in indexes
                       if not c.message_index_offsets
                       or selected.intersection(c.message_index_offsets)]
        pending: list = []                     # heap of (log_time, chunk_offset, index, ...)
        with open(self.mcap_path, "rb") as stream:
            for chunk_index in indexes:
                bound = (chunk_index.message_start_time, chunk_index.chunk_start_offset)
                while pending and pending[0][:2] < bound:
                    t, _, _, c, d = heapq.heappop(pending)
                    yield BagMessage(*info[c], t, d)
                offset = chunk_index.chunk_start_offset
                try:
                    content = _read_chunk(stream, offset)
                except _BROKEN:
                    raise BagError(f"{self.mcap_path}: damaged chunk at byte {offset} "
                                   f"(--recover reads every other chunk)") from None
                for t, i, c, d in content.messages:
                    if (selected is None or c in selected) and c in info:
                        heapq.heappush(pending, (t, offset, i, c, d))
            while pending:
                t, _, _, c, d = heapq.heappop(pending)
                yield BagMessage(*info[c], t, d)


def open_bag(path, recover: bool = False) -> Bag:
    """Open a bag directory (or .mcap file); ``BagError`` if it cannot be read."""
    return Bag(path, recover=recover)
