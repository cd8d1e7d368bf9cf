"""Decode many CDR messages of one layout at once, into numpy columns.

A lockstep recording holds ~10^5 messages per topic that differ only in their
numbers: the same joint names, the same array lengths, so the same bytes
everywhere but in the stamp and the values.  ``columns`` finds where those
numbers sit by serializing a probe message with ``rclpy`` (sentinel values in
every wanted field), checks that every message equals that template outside
those places, and then slices all the numbers out with numpy.  A message
whose bytes outside the numbers equal the template's decodes, by CDR's own
rules, to the template with its numbers put in: so the columns are exactly
what ``rclpy.serialization.deserialize_message`` gives, only without building
10^5 Python objects.  Fast CDR leaves alignment padding
uninitialized, so bytes where the messages differ from the template are
accepted only if they are padding (flipping them leaves the decoded message
unchanged).  Whenever the messages do not share one layout it returns None
and the caller decodes one message at a time.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Field:
    """One number, or one fixed-length array of numbers, of a message."""

    key: str
    get: Callable            # msg -> scalar or sequence
    set: Callable            # (msg, value) -> None
    dtype: str               # 'f8' (float64), 'i4' (int32) or 'u4' (uint32)


_SIZE = {"f8": 8, "i4": 4, "u4": 4}
_CHUNK = 8192   # rows compared at a time


def _all_padding(probe_bytes: bytes, found: np.ndarray, values: np.ndarray, cls,
                 deserialize) -> bool:
    """Whether the bytes at ``found`` are alignment padding.

    Fast CDR leaves padding bytes as it finds them in memory, so messages of one
    layout can differ there.  The probe with those bytes set to values real
    messages hold there must decode to the same message: a byte of data would
    change it (or break it).
    """
    changed = np.frombuffer(probe_bytes, dtype=np.uint8).copy()
    changed[found] = values[found]
    try:
        return deserialize(changed.tobytes(), cls) == deserialize(probe_bytes, cls)
    except Exception:
        return False


def _fit(probe_bytes: bytes, first: bytes, probe, cls, deserialize) -> bytes | None:
    """The probe's bytes at the messages' length, or None.

    rclpy's serializer may append bytes past the message (it sizes its buffer
    for the worst-case alignment of empty sequences) where another writer
    does not, or the other way round: trailing bytes beyond the message are
    cut from, or taken from the first message onto, the probe, as long as it
    still decodes to the probe.
    """
    length = len(first)
    if len(probe_bytes) == length:
        return probe_bytes
    if len(probe_bytes) > length:
        fitted = probe_bytes[:length]
    else:
        fitted = probe_bytes + first[len(probe_bytes):]
    try:
        return fitted if deserialize(fitted, cls) == probe else None
    except Exception:
        return None


def _sentinel(dtype: str, k: int) -> tuple:
    """A value of dtype, and its little-endian bytes, unlikely anywhere else in a message."""
    if dtype == "f8":
        raw = struct.pack("<I", 0xC0DE0000 + k) + b"\x5a\xa5\xa5\x3f"
        return struct.unpack("<d", raw)[0], raw
    value = 0x7A5A0000 + k
    return value, struct.pack("<I", value)


def columns(datas: list, cls, fields: list, deserialize, serialize):
    """(template message, {key: array}) for messages of one layout, else None.

    A scalar field gives an (N,) array, an array field of length n an (N, n)
    array; int fields are int64, float fields float64.
    """
    if not datas:
        return None
    length = len(datas[0])
    if any(len(d) != length for d in datas):
        return None
    template = deserialize(datas[0], cls)
    probe = deserialize(datas[0], cls)
    k = 0
    places = []   # (key, is_array, dtype, [offset, ...])
    wanted = []
    for f in fields:
        value = f.get(template)
        is_array = not isinstance(value, (int, float))
        n = len(value) if is_array else 1
        sentinels = []
        for _ in range(n):
            sentinels.append(_sentinel(f.dtype, k))
            k += 1
        values = [s[0] for s in sentinels]
        f.set(probe, values if is_array else values[0])
        wanted.append((f, is_array, sentinels))
    probe_bytes = _fit(bytes(serialize(probe)), datas[0], probe, cls, deserialize)
    if probe_bytes is None:
        return None
    mask = np.zeros(length, dtype=bool)
    for f, is_array, sentinels in wanted:
        offsets = []
        for _, raw in sentinels:
            at = probe_bytes.find(raw)
            if at < 0 or probe_bytes.find(raw, at + 1) >= 0:
                return None
            offsets.append(at)
            mask[at:at + len(raw)] = True
        places.append((f.key, is_array, f.dtype, offsets))
    rows = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), length)
    tpl = np.frombuffer(probe_bytes, dtype=np.uint8)
    found = np.zeros(length, dtype=bool)     # where some message differs from the probe
    values = np.zeros(length, dtype=np.uint8)  # what the first such message holds there
    for start in range(0, len(datas), _CHUNK):
        chunk = rows[start:start + _CHUNK]
        d = chunk != tpl
        d[:, mask] = False
        new = d.any(axis=0) & ~found
        if new.any():
            cols = np.flatnonzero(new)
            values[cols] = chunk[np.argmax(d[:, cols], axis=0), cols]
            found |= new
    if found.any() and not _all_padding(probe_bytes, found, values, cls, deserialize):
        return None
    out = {}
    for key, is_array, dtype, offsets in places:
        size = _SIZE[dtype]
        cols = [np.ascontiguousarray(rows[:, o:o + size]).view("<" + dtype).reshape(-1)
                for o in offsets]
        if dtype != "f8":
            cols = [c.astype(np.int64) for c in cols]
        if is_array:
            out[key] = (np.stack(cols, axis=1) if cols
                        else np.zeros((len(datas), 0), dtype=np.float64))
        else:
            out[key] = cols[0]
    return template, out
