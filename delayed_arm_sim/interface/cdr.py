"""Plain-CDR bytes of the loop messages: one message, or a whole column at once.

ROS-free (numpy and ``struct``), so the nodes, the recorder, the headless run
and ``report`` share it.  The nodes publish ready CDR bytes and take raw bytes
from their subscriptions: building rclpy message objects costs more than the
physics.  Layouts are the ROS 2 .msg files under XCDR1 ("plain CDR"):
primitives aligned to their size from the end of the 4-byte encapsulation
header, strings as uint32 length (with the NUL) + bytes + NUL, sequences as
uint32 count + elements.

An encoder is one message shape (names, array lengths): a constant template
with the numbers at fixed offsets, so a numpy structured dtype encodes
(``encode_column``) or decodes (``decode_column``) ~10^5 messages without a
Python loop.  A row that equals the template outside the numbers and the
alignment padding (which Fast CDR leaves uninitialized) decodes to it.

CDR_LE and CDR_BE are read; for any other encapsulation the readers return
``None``, and the caller refuses the buffer or hands it to rclpy
(``ros/wire.py``).  ``test_cdr`` checks every layout against rclpy's serializer.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from delayed_arm_sim.core.timebase import NS_PER_S

CDR_LE = b"\x00\x01\x00\x00"
#: Second byte of the encapsulation header -> byte order, for the encodings read here.
PLAIN_CDR = {0x00: ">", 0x01: "<"}       # CDR_BE, CDR_LE
_CODES = {"i": "i4", "I": "u4", "d": "f8"}
#: What the readers raise on a buffer that is short or malformed.
DECODE_ERRORS = (struct.error, ValueError, IndexError, UnicodeDecodeError)


class OtherRun(Exception):
    """What a reader given a run id (``frame_id``) raises on a message whose
    header.frame_id is another: a message of another run, or of no run."""


def frame_id_cdr(frame_id: str) -> bytes:
    """header.frame_id as CDR_LE writes it right after the stamp (bytes 12 on of
    every Header-carrying message): the constant a run's messages share."""
    body = frame_id.encode() + b"\x00"
    return struct.pack("<I", len(body)) + body


@dataclass(frozen=True)
class Column:
    """What ``decode_column`` finds: ``values`` (a structured array of the rows that
    have the layout) and ``rows`` (their indices among the buffers given)."""

    values: np.ndarray
    rows: np.ndarray


class _Fixed:
    """A fixed layout, described field by field (``_add``, ``_string``) and then
    ``_finish``-ed: struct packing for one message, numpy for columns."""

    def _start(self):
        self._fmt = ["<", "4s"]   # the encapsulation, outside the alignment origin
        self._offset = 0          # from the end of the encapsulation header
        self._fields = []         # (name, absolute offset, numpy dtype, count)
        self._padding = []        # absolute offsets of alignment padding bytes

    def _align(self, n: int):
        pad = (-self._offset) % n
        if pad:
            self._fmt.append(f"{pad}x")
            self._padding.extend(range(4 + self._offset, 4 + self._offset + pad))
            self._offset += pad

    def _add(self, code: str, size: int, count: int = 1, name: str | None = None):
        self._align(size)
        if name is not None:
            self._fields.append((name, 4 + self._offset, _CODES[code], count))
        self._fmt.append(f"{count}{code}" if count != 1 else code)
        self._offset += size * count

    def _stamp(self, prefix: str = ""):
        self._add("i", 4, name=prefix + "sec")
        self._add("I", 4, name=prefix + "nanosec")

    def _header_and_names(self, frame_id: str, names) -> None:
        """header (stamp, frame_id) then a sequence of names: the names packed as
        one constant block ``_const`` (fast packing)."""
        self._stamp()
        args = []
        for text in (frame_id, None, *names):
            self._align(4)
            self._fmt.append("I")
            self._offset += 4
            if text is None:                     # the names' count
                args.append(len(names))
                continue
            body = text.encode() + b"\x00"
            self._fmt.append(f"{len(body)}s")
            self._offset += len(body)
            args += [len(body), body]
        self._const = struct.pack("<" + "".join(self._fmt[4:]), *args)
        self._fmt[4:] = [f"{len(self._const)}s"]

    def _finish(self, template_args):
        self.struct = struct.Struct("".join(self._fmt))
        self._pack = self.struct.pack
        self.size = self.struct.size
        self.template = self.struct.pack(*template_args)
        fields = self._fields
        self.dtype = np.dtype({
            "names": [f[0] for f in fields],
            "formats": [(f"<{d}", (c,)) if c != 1 else f"<{d}" for _, _, d, c in fields],
            "offsets": [f[1] for f in fields],
            "itemsize": self.size,
        })
        variable = np.zeros(self.size, dtype=bool)
        variable[2:4] = True                       # encapsulation options
        variable[self._padding] = True
        for _, offset, dtype, count in fields:
            variable[offset:offset + int(dtype[1]) * count] = True
        self._constant = np.flatnonzero(~variable)
        self._places = {name: (offset, "<" + dtype, count)
                        for name, offset, dtype, count in fields}
        self._template_row = np.frombuffer(self.template, dtype=np.uint8)

    def set_field(self, rows: np.ndarray, name: str, values) -> None:
        """Write ``values`` (n,) or (n, count) into field ``name`` of every row."""
        offset, dtype, count = self._places[name]
        data = np.ascontiguousarray(np.broadcast_to(values, (len(rows), count) if count != 1
                                                    else (len(rows),)), dtype=dtype)
        width = data.itemsize * count
        rows[:, offset:offset + width] = data.view(np.uint8).reshape(len(rows), width)

    def _stamped(self, t_ns) -> np.ndarray:
        """(N, size) uint8: the template once per stamp, the stamps filled in."""
        rows = tile(self.template, len(t_ns))
        t = np.asarray(t_ns, dtype=np.int64)
        sec = t // NS_PER_S
        self.set_field(rows, "sec", sec)
        self.set_field(rows, "nanosec", t - sec * NS_PER_S)
        return rows

    def decode_column(self, datas) -> Column:
        """The buffers (bytes, any lengths) that have exactly this layout, decoded.

        A buffer matches if it is at least ``size`` long (writers may append
        padding) and equals the template at every constant byte.
        """
        lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
        picked = []
        for length in np.unique(lengths[lengths >= self.size]):
            idx = np.flatnonzero(lengths == length)
            joined = b"".join([datas[i] for i in idx])
            rows = np.frombuffer(joined, dtype=np.uint8).reshape(len(idx), int(length))
            rows = rows[:, :self.size]
            match = (rows[:, self._constant] == self._template_row[self._constant]).all(axis=1)
            if match.any():
                picked.append((idx[match], np.ascontiguousarray(rows[match])))
        if not picked:
            return Column(np.zeros(0, dtype=self.dtype), np.zeros(0, dtype=np.int64))
        order = np.concatenate([p[0] for p in picked])
        rows = np.concatenate([p[1] for p in picked])
        sort = np.argsort(order, kind="stable")
        return Column(rows[sort].view(self.dtype).reshape(len(order)), order[sort])


def tile(row: bytes, n: int) -> np.ndarray:
    """(n, len(row)) uint8, writable: ``row`` n times (one pass over new memory)."""
    out = np.empty((n, len(row)), dtype=np.uint8)
    out[:] = np.frombuffer(row, dtype=np.uint8)
    return out


def stamps_ns(column: np.ndarray, prefix: str = "") -> np.ndarray:
    """int64 ns of the ``sec``/``nanosec`` fields of a decoded column."""
    return (column[prefix + "sec"].astype(np.int64) * NS_PER_S
            + column[prefix + "nanosec"].astype(np.int64))


class JointStateEncoder(_Fixed):
    """sensor_msgs/JointState with fixed names and n values per array present.

    ``encode(t_ns, position, velocity, effort)``: each a sequence of n floats,
    or ``None`` for an empty array (as in ``/effort_command``: effort only).
    ``sizes`` gives each array's length instead (a layout met in a recording).
    """

    ARRAYS = ("position", "velocity", "effort")

    def __init__(self, names, position: bool = True, velocity: bool = True,
                 effort: bool = True, frame_id: str = "", sizes=None):
        self.n = len(names)
        self.names = tuple(names)
        self.frame_id = frame_id
        if sizes is None:
            sizes = tuple(self.n if has else 0 for has in (position, velocity, effort))
        self.sizes = tuple(int(s) for s in sizes)
        self.present = tuple(s > 0 for s in self.sizes)
        self._start()
        self._header_and_names(frame_id, names)
        for key, size in zip(self.ARRAYS, self.sizes):
            self._add("I", 4)                    # sequence length
            if size:
                self._add("d", 8, size, name=key)
        args = [CDR_LE, 0, 0, self._const]
        for size in self.sizes:
            args += [size, *[0.0] * size]
        self._finish(args)

    def encode(self, t_ns: int, position=None, velocity=None, effort=None) -> bytes:
        sec, nanosec = divmod(t_ns, NS_PER_S)
        args = [CDR_LE, sec, nanosec, self._const]
        for size, values in zip(self.sizes, (position, velocity, effort)):
            args.append(size)
            if size:
                args.extend(values)
        return self._pack(*args)

    def encode_column(self, t_ns, position=None, velocity=None, effort=None) -> np.ndarray:
        """(N, size) uint8, a message per row, for stamps ``t_ns`` (N,) and (N, n) arrays."""
        rows = self._stamped(t_ns)
        for key, size, values in zip(self.ARRAYS, self.sizes, (position, velocity, effort)):
            if size:
                self.set_field(rows, key, values)
        return rows


class ClockEncoder(_Fixed):
    """rosgraph_msgs/Clock."""

    def __init__(self):
        self._start()
        self._stamp()
        self._finish([CDR_LE, 0, 0])

    def encode(self, t_ns: int) -> bytes:
        sec, nanosec = divmod(t_ns, NS_PER_S)
        return self._pack(CDR_LE, sec, nanosec)

    def encode_column(self, t_ns) -> np.ndarray:
        """(N, size) uint8: a message per stamp."""
        return self._stamped(t_ns)


class JointTrajectoryEncoder(_Fixed):
    """trajectory_msgs/JointTrajectory with fixed joint names and ``points`` points,
    each with positions, velocities and accelerations of len(joint_names) and no
    effort, at ``time_from_start`` offsets given once (ns).

    In a decoded column, point j's fields are ``p{j}.positions``, ``p{j}.velocities``,
    ``p{j}.accelerations`` and ``p{j}.sec``/``p{j}.nanosec`` (its time_from_start).
    """

    KEYS = ("positions", "velocities", "accelerations")

    def __init__(self, joint_names, offsets_ns, frame_id: str = ""):
        n = self.n = len(joint_names)
        self.names = tuple(joint_names)
        self.frame_id = frame_id
        self.points = len(offsets_ns)
        self._start()
        self._header_and_names(frame_id, joint_names)
        self._add("I", 4)                   # number of points
        self._durations = [divmod(int(offset), NS_PER_S) for offset in offsets_ns]
        args = [CDR_LE, 0, 0, self._const, self.points]
        for j, (d_sec, d_ns) in enumerate(self._durations):
            for key in self.KEYS:
                self._add("I", 4)
                self._add("d", 8, n, name=f"p{j}.{key}")
            self._add("I", 4)               # effort: empty
            self._stamp(f"p{j}.")           # time_from_start
            args += [n, *[0.0] * n, n, *[0.0] * n, n, *[0.0] * n, 0, d_sec, d_ns]
        self._finish(args)

    def encode(self, t_ns: int, samples) -> bytes:
        """``samples``: per point (positions, velocities, accelerations)."""
        sec, nanosec = divmod(t_ns, NS_PER_S)
        n = self.n
        args = [CDR_LE, sec, nanosec, self._const, self.points]
        for (y, yd, ydd), (d_sec, d_ns) in zip(samples, self._durations):
            args += (n, *y, n, *yd, n, *ydd, 0, d_sec, d_ns)
        return self._pack(*args)

    def encode_column(self, t_ns, positions, velocities, accelerations) -> np.ndarray:
        """(N, size) uint8 for stamps (N,) and per-point values, each (N, points, n)."""
        rows = self._stamped(t_ns)
        for j in range(self.points):
            for key, values in zip(self.KEYS, (positions, velocities, accelerations)):
                self.set_field(rows, f"p{j}.{key}", values[:, j])
        return rows


# ---------------------------------------------------------------- readers


class _Reader:
    """Cursor over one CDR buffer; offsets relative to the end of the header."""

    __slots__ = ("data", "pos", "e")

    def __init__(self, data: bytes):
        self.data = data
        self.pos = 4
        self.e = PLAIN_CDR[data[1]]

    def _align(self, n):
        self.pos += (-(self.pos - 4)) % n

    def _unpack(self, code: str):
        self._align(4)
        (v,) = struct.unpack_from(self.e + code, self.data, self.pos)
        self.pos += 4
        return v

    def u32(self) -> int:
        return self._unpack("I")

    def count(self) -> int:
        """A sequence's length, refused past the buffer's."""
        n = self.u32()
        if n > len(self.data):
            raise ValueError("sequence longer than the buffer")
        return n

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data):
            raise ValueError("string runs past the buffer")
        s = self.data[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return s

    def strings(self) -> tuple:
        return tuple(self.string() for _ in range(self.count()))

    def doubles(self) -> tuple:
        n = self.u32()
        if n == 0:
            return ()
        self._align(8)
        v = struct.unpack_from(f"{self.e}{n}d", self.data, self.pos)
        self.pos += 8 * n
        return v

    def time_ns(self) -> int:
        sec = self._unpack("i")
        return sec * NS_PER_S + self.u32()

    def header(self, frame_id: str = "") -> tuple[int, str]:
        """(stamp ns, frame_id) of a Header; ``OtherRun`` if ``frame_id`` is
        given and the header's is another."""
        t = self.time_ns()
        frame = self.string()
        if frame_id and frame != frame_id:
            raise OtherRun(frame)
        return t, frame


def _reader(data) -> _Reader | None:
    """A cursor over a plain-CDR buffer; None for another encapsulation."""
    if len(data) < 4 or data[0] != 0 or data[1] not in PLAIN_CDR:
        return None
    return _Reader(data)


def _joint_state(r: _Reader, frame_id: str):
    t, frame = r.header(frame_id)
    return frame, (t, r.strings(), r.doubles(), r.doubles(), r.doubles())


def read_joint_state(data: bytes, frame_id: str = ""):
    """(stamp_ns, names, position, velocity, effort), or None if not plain CDR.

    Raises one of ``DECODE_ERRORS`` on a malformed buffer, and ``OtherRun`` if
    ``frame_id`` is given and the message's is another.
    """
    r = _reader(data)
    return None if r is None else _joint_state(r, frame_id)[1]


def _joint_trajectory(r: _Reader, frame_id: str):
    t, frame = r.header(frame_id)
    names = r.strings()
    points = []
    for _ in range(r.count()):
        y, yd, ydd, _effort = r.doubles(), r.doubles(), r.doubles(), r.doubles()
        points.append((r.time_ns(), y, yd, ydd))
    return frame, (t, names, points)


def read_joint_trajectory(data: bytes, frame_id: str = ""):
    """(stamp_ns, joint_names, [(t_from_start_ns, positions, velocities,
    accelerations)]) or None if not plain CDR.  A ``frame_id`` given:
    ``OtherRun`` for a message with another."""
    r = _reader(data)
    return None if r is None else _joint_trajectory(r, frame_id)[1]


def header_frame_id(data: bytes) -> str | None:
    """header.frame_id of a Header-carrying message, or None if not plain CDR."""
    r = _reader(data)
    return None if r is None else r.header()[1]


_TIME = {"<": struct.Struct("<iI").unpack_from, ">": struct.Struct(">iI").unpack_from}


def stamp_ns(data) -> int | None:
    """The builtin_interfaces/Time a message opens with (Clock's ``clock``, every
    Header's ``stamp``), ns; None for an encapsulation not read here.

    Raises ``ValueError`` (struct.error) if the buffer is too short.
    """
    if len(data) < 4 or data[0] != 0 or data[1] not in PLAIN_CDR:
        return None
    sec, nanosec = _TIME[PLAIN_CDR[data[1]]](data, 4)
    return sec * NS_PER_S + nanosec


def layout_of_joint_state(data: bytes) -> JointStateEncoder | None:
    """The fixed layout of a plain-CDR JointState buffer (to decode others like it)."""
    r = _reader(data)
    if r is None:
        return None
    frame_id, (_, names, *arrays) = _joint_state(r, "")
    return JointStateEncoder(names, frame_id=frame_id, sizes=[len(a) for a in arrays])


def layout_of_joint_trajectory(data: bytes) -> JointTrajectoryEncoder | None:
    """The fixed layout of a plain-CDR JointTrajectory buffer whose points all carry
    positions, velocities, accelerations of len(joint_names) and no effort; else None."""
    r = _reader(data)
    if r is None:
        return None
    frame_id, (_, names, points) = _joint_trajectory(r, "")
    n = len(names)
    if any(len(y) != n or len(yd) != n or len(ydd) != n for _, y, yd, ydd in points):
        return None
    enc = JointTrajectoryEncoder(names, [p[0] for p in points], frame_id=frame_id)
    return enc if len(enc.template) <= len(data) else None


class JointTrajectoryReader:
    """``read_joint_trajectory`` with a fast path for a
    layout seen before (the reference node sends one layout, 100 points a message).

    The first buffer is read by the generic reader and its fixed layout learnt
    (``layout_of_joint_trajectory``); a later buffer of that length that equals
    the layout's template at every constant byte (names, counts) is unpacked
    with one precompiled struct: the same values, about five times faster.
    Anything else goes through the generic reader and becomes the layout to
    expect.  ``frame_id`` (a run id): a message with another header.frame_id
    raises ``OtherRun`` (the fast path's constant bytes hold the frame_id);
    empty: any frame_id is read.
    """

    def __init__(self, frame_id: str = ""):
        self.frame_id = frame_id
        self._layout = None

    def _learn(self, data: bytes) -> None:
        try:
            layout = layout_of_joint_trajectory(data)
        except DECODE_ERRORS:
            layout = None
        if layout is None or len(data) != layout.size or layout.points == 0:
            self._layout = None
            return
        n = layout.n
        stride = 3 * (1 + n) + 3     # per point: 3 arrays with counts, effort count, duration
        # unpacked: encapsulation, sec, nanosec, names, count, then the points
        self._points = [(at + 3 * n + 4, slice(at + 1, at + 1 + n),
                         slice(at + 2 + n, at + 2 + 2 * n), slice(at + 3 + 2 * n, at + 3 + 3 * n))
                        for at in range(5, 5 + stride * layout.points, stride)]
        self._layout = layout
        self._expected = layout._template_row[layout._constant]

    def read(self, data: bytes):
        """(stamp_ns, joint_names, [(time_from_start_ns, positions, velocities,
        accelerations)]), or None if not plain CDR; ``ValueError`` if malformed."""
        layout = self._layout
        if layout is not None and len(data) == layout.size and data[:2] == b"\x00\x01":
            row = np.frombuffer(data, dtype=np.uint8)
            if np.array_equal(row[layout._constant], self._expected):
                v = layout.struct.unpack(data)
                return (v[1] * NS_PER_S + v[2], layout.names,
                        [(v[d] * NS_PER_S + v[d + 1], v[y], v[yd], v[ydd])
                         for d, y, yd, ydd in self._points])
        values = read_joint_trajectory(data, self.frame_id)
        if values is not None:
            self._learn(data)
        return values


class JointStateReader:
    """``read_joint_state`` with a fast path for the layout the loop sends.

    A buffer in exactly the layout ``JointStateEncoder(names, ..., frame_id)``
    writes (CDR_LE, this frame_id, these names, arrays of this size) is unpacked
    with one precompiled struct; anything else goes through the generic reader,
    which, given a ``frame_id`` (a run id), raises ``OtherRun`` for a message
    with another (empty: any frame_id is read).
    """

    def __init__(self, names, position: bool = True, velocity: bool = True,
                 effort: bool = True, frame_id: str = ""):
        enc = JointStateEncoder(names, position, velocity, effort, frame_id=frame_id)
        n = len(names)
        self.names = tuple(names)
        self.frame_id = frame_id
        self._struct = enc.struct
        self._const = enc._const
        self._end = 12 + len(enc._const)
        # unpacked values: encapsulation, sec, nanosec, const, then per array
        # its count and (if present) its n values
        self._counts, self._slices, at = [], [], 4
        for has in enc.present:
            self._counts.append((at, n if has else 0))
            self._slices.append(slice(at + 1, at + 1 + n) if has else slice(0, 0))
            at += 1 + (n if has else 0)

    def read(self, data: bytes):
        """(stamp_ns, names, position, velocity, effort), or None if not plain CDR."""
        if (len(data) >= self._struct.size and data[:2] == b"\x00\x01"
                and data[12:self._end] == self._const):
            v = self._struct.unpack_from(data)
            if all(v[i] == n for i, n in self._counts):
                p, q, r = self._slices
                return v[1] * NS_PER_S + v[2], self.names, v[p], v[q], v[r]
        return read_joint_state(data, self.frame_id)
