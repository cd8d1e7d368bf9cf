"""Plain-CDR bytes of the loop messages, built and read with ``struct``.

The loop sends ~15,000 messages per simulated second.  Building an rclpy
message object and having rclpy convert it to C and serialize it costs more
than the physics; so the nodes publish ready CDR bytes (``publish(bytes)``) and
take raw bytes from their subscriptions, and the headless run writes the same
bytes into its bag.  The layouts are those of the ROS 2 .msg files under
XCDR1 ("plain CDR", encapsulation CDR_LE), which Fast DDS uses for ROS types:
primitives aligned to their size relative to the end of the 4-byte
encapsulation header, strings as uint32 length (with the NUL) + bytes + NUL,
sequences as uint32 count + elements.  The readers accept CDR_LE and CDR_BE
and hand anything else (e.g. XCDR2 from another DDS) back as ``None`` so the
caller can fall back to rclpy's deserializer.  ``test_cdr`` checks every
layout byte for byte against rclpy's own serializer.
"""

from __future__ import annotations

import struct

from delayed_arm_sim.core.timebase import NS_PER_S

CDR_LE = b"\x00\x01\x00\x00"
_LITTLE, _BIG = 0x01, 0x00


class _Layout:
    """Accumulates a struct format for one fixed message layout."""

    def __init__(self):
        self.fmt = ["<"]
        self.offset = 0           # from the end of the encapsulation header

    def align(self, n: int):
        pad = (-self.offset) % n
        if pad:
            self.fmt.append(f"{pad}x")
            self.offset += pad

    def add(self, code: str, size: int, count: int = 1):
        self.align(size)
        self.fmt.append(f"{count}{code}" if count != 1 else code)
        self.offset += size * count

    def raw(self, data: bytes):
        """Constant bytes (alignment already handled by the caller)."""
        self.fmt.append(f"{len(data)}s")
        self.offset += len(data)

    def struct(self) -> struct.Struct:
        return struct.Struct("".join(self.fmt))


def _header_and_names(offset: int, frame_id: str, names) -> bytes:
    """header.frame_id then a sequence<string>, from ``offset``, as constant bytes
    (with their alignment padding)."""
    out = b""

    def pad4():
        return b"\x00" * ((-(offset + len(out))) % 4)

    for text in (frame_id,):
        out += pad4()
        body = text.encode() + b"\x00"
        out += struct.pack("<I", len(body)) + body
    out += pad4() + struct.pack("<I", len(names))
    for name in names:
        out += pad4()
        body = name.encode() + b"\x00"
        out += struct.pack("<I", len(body)) + body
    return out


class JointStateEncoder:
    """sensor_msgs/JointState with fixed names and n values per array present.

    ``encode(t_ns, position, velocity, effort)``: each a sequence of n floats,
    or ``None`` for an empty array (as in ``/effort_command``: effort only).
    """

    def __init__(self, names, position: bool = True, velocity: bool = True,
                 effort: bool = True, frame_id: str = ""):
        n = len(names)
        self.n = n
        self.present = (position, velocity, effort)
        lay = _Layout()
        lay.fmt.append("4s")              # encapsulation, outside the alignment origin
        lay.add("i", 4)                   # header.stamp.sec
        lay.add("I", 4)                   # header.stamp.nanosec
        const = _header_and_names(lay.offset, frame_id, names)
        lay.raw(const)
        for has in self.present:
            lay.add("I", 4)               # sequence length
            if has and n:
                lay.add("d", 8, n)
        self.struct = lay.struct()
        self._pack = self.struct.pack
        self._const = const

    def encode(self, t_ns: int, position=None, velocity=None, effort=None) -> bytes:
        sec, nanosec = divmod(t_ns, NS_PER_S)
        n = self.n
        args = [CDR_LE, sec, nanosec, self._const]
        for has, values in zip(self.present, (position, velocity, effort)):
            if has:
                args.append(n)
                args.extend(values)
            else:
                args.append(0)
        return self._pack(*args)


class ClockEncoder:
    """rosgraph_msgs/Clock."""

    _pack = struct.Struct("<4siI").pack

    def encode(self, t_ns: int) -> bytes:
        sec, nanosec = divmod(t_ns, NS_PER_S)
        return self._pack(CDR_LE, sec, nanosec)


class JointTrajectoryEncoder:
    """trajectory_msgs/JointTrajectory with fixed joint names and ``points`` points,
    each with positions, velocities and accelerations of len(joint_names) and no
    effort, at ``time_from_start`` offsets given once (ns)."""

    def __init__(self, joint_names, offsets_ns, frame_id: str = ""):
        n = len(joint_names)
        self.n = n
        self.points = len(offsets_ns)
        lay = _Layout()
        lay.fmt.append("4s")
        lay.add("i", 4)
        lay.add("I", 4)
        const = _header_and_names(lay.offset, frame_id, joint_names)
        lay.raw(const)
        lay.add("I", 4)                   # number of points
        self._durations = []
        for offset in offsets_ns:
            for _ in range(3):            # positions, velocities, accelerations
                lay.add("I", 4)
                lay.add("d", 8, n)
            lay.add("I", 4)               # effort: empty
            lay.add("i", 4)               # time_from_start.sec
            lay.add("I", 4)               # time_from_start.nanosec
            self._durations.append(divmod(int(offset), NS_PER_S))
        self._pack = lay.struct().pack
        self._const = const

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


# ---------------------------------------------------------------- readers


class _Reader:
    """Cursor over one CDR buffer; offsets relative to the end of the header."""

    __slots__ = ("data", "pos", "e")

    def __init__(self, data: bytes):
        if len(data) < 4 or data[0] != 0 or data[1] not in (_LITTLE, _BIG):
            raise _NotPlainCDR
        self.data = data
        self.pos = 4
        self.e = "<" if data[1] == _LITTLE else ">"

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
        s = self.data[self.pos:self.pos + n - 1].decode()
        self.pos += n
        return s

    def strings(self) -> tuple:
        return tuple(self.string() for _ in range(self.u32()))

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


def read_joint_state(data: bytes):
    """(stamp_ns, names, position, velocity, effort), or None if not plain CDR.

    Raises ``ValueError`` (struct.error / UnicodeDecodeError) on a malformed buffer.
    """
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    t = r.time_ns()
    r.string()                             # frame_id
    return t, r.strings(), r.doubles(), r.doubles(), r.doubles()


def read_joint_trajectory(data: bytes):
    """(stamp_ns, joint_names, [(t_from_start_ns, positions, velocities, accelerations)])
    or None."""
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    t = r.time_ns()
    r.string()
    names = r.strings()
    points = []
    for _ in range(r.u32()):
        y = r.doubles()
        yd = r.doubles()
        ydd = r.doubles()
        r.doubles()                        # effort
        points.append((r.time_ns(), y, yd, ydd))
    return t, names, points


def read_clock(data: bytes):
    """Clock stamp in ns, or None."""
    try:
        r = _Reader(data)
    except _NotPlainCDR:
        return None
    return r.time_ns()


class JointStateReader:
    """``read_joint_state`` with a fast path for the layout the loop sends.

    A buffer in exactly the layout ``JointStateEncoder(names, ...)`` writes
    (CDR_LE, empty frame_id, these names, arrays of this size) is unpacked with
    one precompiled struct; anything else goes through the generic reader.
    """

    def __init__(self, names, position: bool = True, velocity: bool = True,
                 effort: bool = True):
        enc = JointStateEncoder(names, position, velocity, effort)
        n = len(names)
        self.names = tuple(names)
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
        return read_joint_state(data)
