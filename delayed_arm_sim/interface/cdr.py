"""Plain-CDR bytes of the loop messages: one message, or a whole column at once.

The one CDR module of the project, and ROS-free (numpy and ``struct`` only), so
the nodes, the recorder, the headless run and ``report`` share it, and the
last two run where rclpy is not installed.

The loop sends ~15,000 messages per simulated second.  Building an rclpy
message object and having rclpy convert it to C and serialize it costs more
than the physics; so the nodes publish ready CDR bytes (``publish(bytes)``) and
take raw bytes from their subscriptions, and the headless run writes the same
bytes into its bag.  The layouts are those of the ROS 2 .msg files under
XCDR1 ("plain CDR", encapsulation CDR_LE), which Fast DDS uses for ROS types:
primitives aligned to their size relative to the end of the 4-byte
encapsulation header, strings as uint32 length (with the NUL) + bytes + NUL,
sequences as uint32 count + elements.

A ``Layout`` is one message shape (names, array lengths): its bytes are a
constant template with the numbers at fixed offsets, so a numpy structured
dtype over equal-length rows encodes (``encode_column``) or decodes
(``decode_column``) ~10^5 messages without a Python loop.  A row whose bytes
outside the numbers and the alignment padding (which Fast CDR leaves
uninitialized) equal the template decodes, by CDR's own rules, to the template
with its numbers put in.

Encapsulations: CDR_LE and CDR_BE are read here; every other one (PL_CDR,
XCDR2 in its plain, delimited and parameter-list forms) makes the readers
return ``None`` (``stamp_ns`` too), so that the caller refuses the buffer or
hands it to the one fallback, rclpy's deserializer (``ros/wire.py``, and
``report/recording.py`` only where rclpy exists).  ``test_cdr`` checks every
layout against rclpy's own serializer.
"""

from __future__ import annotations

import operator
import struct
from dataclasses import dataclass

import numpy as np

from delayed_arm_sim.core.timebase import NS_PER_S

CDR_LE = b"\x00\x01\x00\x00"
#: Second byte of the encapsulation header -> byte order, for the encodings read here.
PLAIN_CDR = {0x00: ">", 0x01: "<"}       # CDR_BE, CDR_LE
ENCAPSULATION_NAMES = {
    0x00: "CDR_BE", 0x01: "CDR_LE", 0x02: "PL_CDR_BE", 0x03: "PL_CDR_LE",
    0x06: "CDR2_BE", 0x07: "CDR2_LE", 0x08: "D_CDR2_BE", 0x09: "D_CDR2_LE",
    0x0A: "PL_CDR2_BE", 0x0B: "PL_CDR2_LE",
}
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


def encapsulation(data) -> str:
    """The name of a buffer's CDR encapsulation ('CDR_LE', 'PL_CDR2_LE', ...)."""
    if len(data) < 4 or data[0] != 0:
        return "unknown"
    return ENCAPSULATION_NAMES.get(data[1], f"unknown (0x{data[1]:02x})")


class _Layout:
    """Accumulates a struct format, and the place of every named number, for one layout."""

    def __init__(self):
        self.fmt = ["<", "4s"]    # the encapsulation, outside the alignment origin
        self.offset = 0           # from the end of the encapsulation header
        self.fields = []          # (name, absolute offset, numpy dtype, count)
        self.padding = []         # absolute offsets of alignment padding bytes

    def align(self, n: int):
        pad = (-self.offset) % n
        if pad:
            self.fmt.append(f"{pad}x")
            self.padding.extend(range(4 + self.offset, 4 + self.offset + pad))
            self.offset += pad

    def add(self, code: str, size: int, count: int = 1, name: str | None = None):
        self.align(size)
        if name is not None:
            self.fields.append((name, 4 + self.offset, _CODES[code], count))
        self.fmt.append(f"{count}{code}" if count != 1 else code)
        self.offset += size * count

    def string(self, text: str):
        self.align(4)
        body = text.encode() + b"\x00"
        self.fmt.append("I")
        self.offset += 4
        self.raw(body)

    def raw(self, data: bytes):
        """Constant bytes (alignment already handled by the caller)."""
        self.fmt.append(f"{len(data)}s")
        self.offset += len(data)

    def struct(self) -> struct.Struct:
        return struct.Struct("".join(self.fmt))


@dataclass(frozen=True)
class Column:
    """What ``decode_column`` finds: ``values`` (a structured array of the rows that
    have the layout) and ``rows`` (their indices among the buffers given)."""

    values: np.ndarray
    rows: np.ndarray


class _Fixed:
    """A fixed layout: struct packing for one message, numpy for columns."""

    def _finish(self, lay: _Layout, template_args):
        self.struct = lay.struct()
        self._pack = self.struct.pack
        self.size = self.struct.size
        self.template = self.struct.pack(*template_args)
        self.dtype = np.dtype({
            "names": [f[0] for f in lay.fields],
            "formats": [(f"<{d}", (c,)) if c != 1 else f"<{d}" for _, _, d, c in lay.fields],
            "offsets": [f[1] for f in lay.fields],
            "itemsize": self.size,
        })
        variable = np.zeros(self.size, dtype=bool)
        variable[2:4] = True                       # encapsulation options
        variable[lay.padding] = True
        for _, offset, dtype, count in lay.fields:
            variable[offset:offset + int(dtype[1]) * count] = True
        self._constant = np.flatnonzero(~variable)
        self._places = {name: (offset, "<" + dtype, count)
                        for name, offset, dtype, count in lay.fields}
        self._template_row = np.frombuffer(self.template, dtype=np.uint8)

    def empty_column(self, n: int) -> np.ndarray:
        """(n, size) uint8: n copies of the template; ``set_field`` fills the numbers."""
        return tile(self.template, n)

    def set_field(self, rows: np.ndarray, name: str, values) -> None:
        """Write ``values`` (n,) or (n, count) into field ``name`` of every row."""
        offset, dtype, count = self._places[name]
        data = np.ascontiguousarray(np.broadcast_to(values, (len(rows), count) if count != 1
                                                    else (len(rows),)), dtype=dtype)
        width = data.itemsize * count
        rows[:, offset:offset + width] = data.view(np.uint8).reshape(len(rows), width)

    def _stamped(self, t_ns) -> np.ndarray:
        rows = self.empty_column(len(t_ns))
        sec, nanosec = _split_ns(t_ns)
        self.set_field(rows, "sec", sec)
        self.set_field(rows, "nanosec", nanosec)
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


def _split_ns(t_ns) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_ns, dtype=np.int64)
    sec = t // NS_PER_S
    return sec, t - sec * NS_PER_S


class JointStateEncoder(_Fixed):
    """sensor_msgs/JointState with fixed names and n values per array present.

    ``encode(t_ns, position, velocity, effort)``: each a sequence of n floats,
    or ``None`` for an empty array (as in ``/effort_command``: effort only).
    ``sizes`` gives each array's length instead (a layout met in a recording).
    """

    ARRAYS = ("position", "velocity", "effort")

    def __init__(self, names, position: bool = True, velocity: bool = True,
                 effort: bool = True, frame_id: str = "", sizes=None):
        n = len(names)
        self.n = n
        self.names = tuple(names)
        self.frame_id = frame_id
        if sizes is None:
            sizes = tuple(n if has else 0 for has in (position, velocity, effort))
        self.sizes = tuple(int(s) for s in sizes)
        self.present = tuple(s > 0 for s in self.sizes)
        lay = _Layout()
        lay.add("i", 4, name="sec")             # header.stamp
        lay.add("I", 4, name="nanosec")
        start = lay.offset
        lay.string(frame_id)
        lay.add("I", 4)                          # names
        for name in names:
            lay.string(name)
        const_fmt = lay.fmt[4:]
        self._const = struct.pack("<" + "".join(const_fmt),
                                  *_const_args(frame_id, names)) if const_fmt else b""
        # rebuild the format with the names as one constant block (fast packing)
        lay.fmt = lay.fmt[:4] + [f"{len(self._const)}s"]
        assert lay.offset - start == len(self._const)
        for key, size in zip(self.ARRAYS, self.sizes):
            lay.add("I", 4)                      # sequence length
            if size:
                lay.add("d", 8, size, name=key)
        args = [CDR_LE, 0, 0, self._const]
        for size in self.sizes:
            args.append(size)
            args.extend([0.0] * size)
        self._finish(lay, args)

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


def _const_args(frame_id, names):
    out = []
    body = frame_id.encode() + b"\x00"
    out += [len(body), body]
    out.append(len(names))
    for name in names:
        body = name.encode() + b"\x00"
        out += [len(body), body]
    return out


class ClockEncoder(_Fixed):
    """rosgraph_msgs/Clock."""

    def __init__(self):
        lay = _Layout()
        lay.add("i", 4, name="sec")
        lay.add("I", 4, name="nanosec")
        self._finish(lay, [CDR_LE, 0, 0])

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

    def __init__(self, joint_names, offsets_ns, frame_id: str = ""):
        n = len(joint_names)
        self.n = n
        self.names = tuple(joint_names)
        self.frame_id = frame_id
        self.points = len(offsets_ns)
        lay = _Layout()
        lay.add("i", 4, name="sec")
        lay.add("I", 4, name="nanosec")
        lay.string(frame_id)
        lay.add("I", 4)
        for name in joint_names:
            lay.string(name)
        self._const = struct.pack("<" + "".join(lay.fmt[4:]), *_const_args(frame_id, joint_names))
        lay.fmt = lay.fmt[:4] + [f"{len(self._const)}s"]
        lay.add("I", 4)                   # number of points
        self._durations = []
        for j, offset in enumerate(offsets_ns):
            for key in ("positions", "velocities", "accelerations"):
                lay.add("I", 4)
                lay.add("d", 8, n, name=f"p{j}.{key}")
            lay.add("I", 4)               # effort: empty
            lay.add("i", 4, name=f"p{j}.sec")       # time_from_start
            lay.add("I", 4, name=f"p{j}.nanosec")
            self._durations.append(divmod(int(offset), NS_PER_S))
        args = [CDR_LE, 0, 0, self._const, self.points]
        for d_sec, d_ns in self._durations:
            args += [n, *[0.0] * n, n, *[0.0] * n, n, *[0.0] * n, 0, d_sec, d_ns]
        self._finish(lay, args)

    def encode(self, t_ns: int, samples) -> bytes:
        """``samples``: per point (positions, velocities, accelerations)."""
        sec, nanosec = divmod(t_ns, NS_PER_S)
        n = self.n
        args = [CDR_LE, sec, nanosec, self._const, self.points]
        for (y, yd, ydd), (d_sec, d_ns) in zip(samples, self._durations):
            args.append(n)
            args.extend(y)
            args.append(n)
            args.extend(yd)
            args.append(n)
            args.extend(ydd)
            args += (0, d_sec, d_ns)
        return self._pack(*args)

    def encode_column(self, t_ns, positions, velocities, accelerations) -> np.ndarray:
        """(N, size) uint8 for stamps (N,) and per-point values, each (N, points, n)."""
        rows = self._stamped(t_ns)
        for j in range(self.points):
            self.set_field(rows, f"p{j}.positions", positions[:, j])
            self.set_field(rows, f"p{j}.velocities", velocities[:, j])
            self.set_field(rows, f"p{j}.accelerations", accelerations[:, j])
        return rows


# ---------------------------------------------------------------- readers


class _Reader:
    """Cursor over one CDR buffer; offsets relative to the end of the header."""

    __slots__ = ("data", "pos", "e")

    def __init__(self, data: bytes):
        if len(data) < 4 or data[0] != 0 or data[1] not in PLAIN_CDR:
            raise _NotPlainCDR
        self.data = data
        self.pos = 4
        self.e = PLAIN_CDR[data[1]]

    def _align(self, n):
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self._align(4)
        (v,) = struct.unpack_from(self.e + "I", self.data, self.pos)
        self.pos += 4
        return v

    def i32(self) -> int:
        self._align(4)
        (v,) = struct.unpack_from(self.e + "i", self.data, self.pos)
        self.pos += 4
        return v

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data):
            raise ValueError("string runs past the buffer")
        s = self.data[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return s

    def strings(self) -> tuple:
        count = self.u32()
        if count > len(self.data):
            raise ValueError("sequence longer than the buffer")
        return tuple(self.string() for _ in range(count))

    def doubles(self) -> tuple:
        n = self.u32()
        if n == 0:
            return ()
        self._align(8)
        v = struct.unpack_from(f"{self.e}{n}d", self.data, self.pos)
        self.pos += 8 * n
        return v

    def time_ns(self) -> int:
        sec = self.i32()
        return sec * NS_PER_S + self.u32()


class _NotPlainCDR(Exception):
    pass


def _header(r: _Reader, frame_id: str) -> int:
    """The stamp (ns) of the Header at ``r``; ``OtherRun`` if ``frame_id`` is
    given and the header's is another."""
    t = r.time_ns()
    frame = r.string()
    if frame_id and frame != frame_id:
        raise OtherRun(frame)
    return t


def read_joint_state(data: bytes, frame_id: str = ""):
    """(stamp_ns, names, position, velocity, effort), or None if not plain CDR.

    Raises ``ValueError`` (struct.error / UnicodeDecodeError) on a malformed
    buffer, and ``OtherRun`` if ``frame_id`` is given and the message's is another.
    """
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    t = _header(r, frame_id)
    return t, r.strings(), r.doubles(), r.doubles(), r.doubles()


def read_joint_trajectory(data: bytes, accelerations: bool = False, frame_id: str = ""):
    """(stamp_ns, joint_names, [(t_from_start_ns, positions, velocities)]) or None;
    with ``accelerations`` each point also has its accelerations, last.  A
    ``frame_id`` given: ``OtherRun`` for a message with another."""
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    t = _header(r, frame_id)
    names = r.strings()
    points = []
    count = r.u32()
    if count > len(data):
        raise ValueError("sequence longer than the buffer")
    for _ in range(count):
        y = r.doubles()
        yd = r.doubles()
        ydd = r.doubles()
        r.doubles()                        # effort
        tfs = r.time_ns()
        points.append((tfs, y, yd, ydd) if accelerations else (tfs, y, yd))
    return t, names, points


def read_float64_multi_array(data: bytes):
    """std_msgs/Float64MultiArray: (dimension labels, data), or None if not plain CDR."""
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    count = r.u32()
    if count > len(data):
        raise ValueError("sequence longer than the buffer")
    labels = []
    for _ in range(count):
        labels.append(r.string())
        r.u32()                            # size
        r.u32()                            # stride
    r.u32()                                # data_offset
    return tuple(labels), r.doubles()


def header_frame_id(data: bytes) -> str | None:
    """header.frame_id of a Header-carrying message, or None if not plain CDR."""
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    r.time_ns()
    return r.string()


def read_clock(data: bytes):
    """Clock stamp in ns, or None."""
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    return r.time_ns()


_TIME = {"<": struct.Struct("<iI").unpack_from, ">": struct.Struct(">iI").unpack_from}


def stamp_ns(data) -> int | None:
    """The builtin_interfaces/Time a message opens with (Clock's ``clock``, every
    Header's ``stamp``), ns; None for an encapsulation not read here.

    Raises ``ValueError`` (struct.error) if the buffer is too short.
    """
    if len(data) < 4 or data[0] != 0:
        return None
    order = PLAIN_CDR.get(data[1])
    if order is None:
        return None
    sec, nanosec = _TIME[order](data, 4)
    return sec * NS_PER_S + nanosec


def layout_of_joint_state(data: bytes) -> JointStateEncoder | None:
    """The fixed layout of a plain-CDR JointState buffer (to decode others like it)."""
    values = read_joint_state(data)
    if values is None:
        return None
    r = _Reader(data)
    r.time_ns()
    frame_id = r.string()
    _, names, *arrays = values
    return JointStateEncoder(names, frame_id=frame_id, sizes=[len(a) for a in arrays])


def layout_of_joint_trajectory(data: bytes) -> JointTrajectoryEncoder | None:
    """The fixed layout of a plain-CDR JointTrajectory buffer whose points all carry
    positions, velocities, accelerations of len(joint_names) and no effort; else None."""
    values = read_joint_trajectory(data, accelerations=True)
    if values is None:
        return None
    r = _Reader(data)
    r.time_ns()
    frame_id = r.string()
    _, names, points = values
    n = len(names)
    if any(len(y) != n or len(yd) != n or len(ydd) != n for _, y, yd, ydd in points):
        return None
    enc = JointTrajectoryEncoder(names, [p[0] for p in points], frame_id=frame_id)
    return enc if len(enc.template) <= len(data) else None


class JointTrajectoryReader:
    """``read_joint_trajectory(data, accelerations=True)`` with a fast path for a
    layout seen before (the reference node sends one layout, 100 points a message).

    The first buffer is read by the generic reader and its fixed layout learnt
    (``layout_of_joint_trajectory``); a later buffer of that length that equals
    the layout's template at every constant byte (names, counts, every point's
    time_from_start) is unpacked with one precompiled struct: the same values
    (Python floats, tuples), about five times faster.  Anything else goes
    through the generic reader and becomes the layout to expect.

    ``frame_id`` (a run id): a message with another header.frame_id raises
    ``OtherRun`` (the fast path's constant bytes hold the frame_id, so only
    the generic reader meets such a message); empty: any frame_id is read.
    """

    def __init__(self, frame_id: str = ""):
        self.frame_id = frame_id
        self._layout = None

    def _learn(self, data: bytes) -> None:
        try:
            layout = layout_of_joint_trajectory(data)
        except (ValueError, struct.error):
            layout = None
        if layout is None or len(data) != layout.size or layout.points == 0:
            self._layout = None
            return
        n = layout.n
        stride = 3 * (1 + n) + 3                # per point: 3 arrays, effort count, duration
        first = 5                                # encapsulation, sec, nanosec, names, count
        self._layout = layout
        self._names = layout.names
        self._points = [(d_sec * NS_PER_S + d_ns,
                         slice(at + 1, at + 1 + n),
                         slice(at + 2 + n, at + 2 + 2 * n),
                         slice(at + 3 + 2 * n, at + 3 + 3 * n))
                        for (d_sec, d_ns), at in zip(
                            layout._durations, range(first, first + stride * layout.points,
                                                     stride))]
        self._constant = layout._constant
        self._expected = layout._template_row[layout._constant]
        # time_from_start is a field of the layout, not a constant byte: checked apart
        durations = [at + 3 * (1 + n) + k
                     for at in range(first, first + stride * layout.points, stride)
                     for k in (1, 2)]
        self._durations = operator.itemgetter(*durations)
        self._expected_durations = self._durations(layout.struct.unpack(layout.template))

    def read(self, data: bytes):
        """(stamp_ns, joint_names, [(time_from_start_ns, positions, velocities,
        accelerations)]), or None if not plain CDR; ``ValueError`` if malformed."""
        layout = self._layout
        if layout is not None and len(data) == layout.size and data[:2] == b"\x00\x01":
            row = np.frombuffer(data, dtype=np.uint8)
            if np.array_equal(row[self._constant], self._expected):
                v = layout.struct.unpack(data)
                if self._durations(v) == self._expected_durations:
                        return (v[1] * NS_PER_S + v[2], self._names,
                            [(tfs, v[y], v[yd], v[ydd]) for tfs, y, yd, ydd in self._points])
        values = read_joint_trajectory(data, accelerations=True, frame_id=self.frame_id)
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
