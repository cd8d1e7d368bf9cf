"""A recording of the loop topics as numpy time series.

``load_recording(bag_dir)`` reads a bag (through ``delayed_arm_sim.bag.reader``)
and ``Recording.from_messages`` turns its messages, CDR bytes as recorded, into
arrays:

- ``/joint_states``: ``t`` (s), ``q``, ``qdot``, ``effort_held`` (N x 2);
- ``/effort_command``: ``t_u`` (s), ``u`` (M x 2);
- ``/reference``: every point of every message, ``points[j]`` at
  ``header.stamp + time_from_start``, deduplicated by time (a point with the
  smaller ``time_from_start`` wins, so ``points[0]`` beats a preview), as
  ``t_ref``, ``ref_pos``, ``ref_vel``, ``ref_acc``; and the same aligned to the
  joint-state times by exact integer nanoseconds as ``y_r``, ``y_r_dot``,
  ``y_r_ddot`` (NaN at a joint-state time no reference point names);
- ``/controller/diagnostics``: ``t_diag`` and ``diagnostics``, a dict
  label -> array, the labels read from each message (a ``JointState``'s
  ``name``/``position``, or a ``Float64MultiArray`` whose ``layout.dim``
  labels its ``data``); a label missing from a message is NaN there.

Every time is kept twice: integer nanoseconds (``*_ns``, exact, for matching)
and float seconds.  Joint values follow ``JOINT_NAMES`` order whatever order a
message lists its ``name`` in.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field

import numpy as np

from delayed_arm_sim.bag import RUN_METADATA
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.experiment.cdr_columns import Field, columns
from delayed_arm_sim.ros.interfaces import (
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    REFERENCE,
)

#: Topics a report cannot do without.
REQUIRED_TOPICS = (JOINT_STATES, EFFORT_COMMAND, REFERENCE)


NAN = float("nan")


class SeriesError(ValueError):
    """A recording that cannot be turned into series; its text is one line."""


@dataclass
class Recording:
    t_ns: np.ndarray            # (N,) int64, /joint_states header.stamp
    t: np.ndarray               # (N,) s
    q: np.ndarray               # (N, 2) rad
    qdot: np.ndarray            # (N, 2) rad/s
    effort_held: np.ndarray     # (N, 2) N m, torque held when the sample was taken
    t_u_ns: np.ndarray          # (M,) int64, /effort_command header.stamp
    t_u: np.ndarray             # (M,) s
    u: np.ndarray               # (M, 2) N m
    t_ref_ns: np.ndarray        # (R,) int64, every reference point's time, unique, sorted
    t_ref: np.ndarray           # (R,) s
    ref_pos: np.ndarray         # (R, 2) y_r
    ref_vel: np.ndarray         # (R, 2) ẏ_r
    ref_acc: np.ndarray         # (R, 2) ÿ_r
    y_r: np.ndarray             # (N, 2) y_r at t_ns (NaN where not recorded)
    y_r_dot: np.ndarray         # (N, 2)
    y_r_ddot: np.ndarray        # (N, 2)
    t_diag_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    t_diag: np.ndarray = field(default_factory=lambda: np.zeros(0))
    diagnostics: dict = field(default_factory=dict)   # label -> (D,) array
    wall_time: float | None = None                    # s, from the bag's run metadata
    topic_counts: dict = field(default_factory=dict)  # topic -> messages in the bag
    metadata: dict = field(default_factory=dict)      # bag metadata name -> {key: value}
    truncated: bool = False                           # read from a file cut short
    note: str | None = None                           # the reader's word on what was recovered

    @classmethod
    def from_messages(cls, messages, *, wall_time=None, metadata=None,
                      required=REQUIRED_TOPICS) -> "Recording":
        """Series from an iterable of ``BagMessage`` (topic, type_name, log_time_ns, data)."""
        return _Decoder().run(messages, wall_time=wall_time,
                              metadata=metadata or {}, required=required)

    @property
    def control_period_ns(self) -> int | None:
        """T_s: the most common spacing of the joint-state stamps (None below 2 samples)."""
        stamps = self.t_ns if len(self.t_ns) >= 2 else self.t_u_ns
        if len(stamps) < 2:
            return None
        steps = np.diff(stamps)
        steps = steps[steps > 0]
        if len(steps) == 0:
            return None
        values, counts = np.unique(steps, return_counts=True)
        return int(values[np.argmax(counts)])


def load_recording(bag_dir, *, required=REQUIRED_TOPICS, recover: bool = False) -> Recording:
    """Read a bag directory (or its .mcap file) into a ``Recording``.

    Raises ``BagError`` (from the reader) for a file that is missing, truncated
    (unless ``recover``: then what complete chunks hold is used) or not a bag,
    and ``SeriesError`` for a bag whose content does not fit.
    """
    from delayed_arm_sim.bag.reader import open_bag

    bag = open_bag(bag_dir, recover=recover)
    for topic in required:
        if topic not in bag.topics:
            raise SeriesError(f"{topic}: topic not in bag {bag.path}")
    wanted = [topic for topic in _Decoder.EXPECTED if topic in bag.topics]
    metadata = {name: dict(values)
                for name, values in (getattr(bag, "metadata", None) or {}).items()}
    recording = Recording.from_messages(bag.messages(wanted),
                                        wall_time=wall_time_from_metadata(metadata),
                                        metadata=metadata, required=required)
    recording.topic_counts = {topic: count for topic, (_, count) in bag.topics.items()}
    recording.truncated = bool(getattr(bag, "truncated", False))
    recording.note = getattr(bag, "note", None)
    return recording


def wall_time_from_metadata(metadata: dict) -> float | None:
    """``wall_time`` (s) of the 'delayed_arm_sim/run' record, None if absent or not a number."""
    text = metadata.get(RUN_METADATA, {}).get("wall_time")
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) and value >= 0 else None


# ---------------------------------------------------------------- decoding

_CLASSES: dict = {}


def message_class(type_name: str):
    """'sensor_msgs/msg/JointState' -> the class sensor_msgs.msg.JointState."""
    cls = _CLASSES.get(type_name)
    if cls is None:
        parts = type_name.split("/")
        if len(parts) != 3 or not all(parts):
            raise SeriesError(f"{type_name!r}: not a ROS 2 type name (pkg/msg/Type)")
        package, kind, name = parts
        try:
            cls = getattr(importlib.import_module(f"{package}.{kind}"), name)
        except (ImportError, AttributeError):
            raise SeriesError(f"{type_name}: message type not installed") from None
        _CLASSES[type_name] = cls
    return cls


def _order(names) -> tuple | None:
    """Index of each of JOINT_NAMES in a message's names; None: already in order."""
    names = tuple(names)
    if names == JOINT_NAMES or not names:
        return None
    try:
        return tuple(names.index(joint) for joint in JOINT_NAMES)
    except ValueError:
        return ()  # a joint is missing


def _pick(values, order) -> tuple:
    """Two joint values in JOINT_NAMES order (NaN where the message has none)."""
    n = len(values)
    if order is None:
        if n == 2:
            return values[0], values[1]
        return (values[0] if n > 0 else NAN, values[1] if n > 1 else NAN)
    return tuple(values[i] if i < n else NAN for i in order)


class _Topic:
    """The raw messages of one topic, in log-time order."""

    def __init__(self, type_name):
        self.type_name = type_name
        self.datas = []
        self.log_times = []


def _stamp_fields(path=("header", "stamp")):
    def obj(m):
        for name in path:
            m = getattr(m, name)
        return m
    return [
        Field("sec", lambda m: obj(m).sec, lambda m, v: setattr(obj(m), "sec", v), "i4"),
        Field("nanosec", lambda m: obj(m).nanosec,
              lambda m, v: setattr(obj(m), "nanosec", v), "u4"),
    ]


def _array_field(key, getter_name):
    return Field(key, lambda m: getattr(m, getter_name),
                 lambda m, v: setattr(m, getter_name, v), "f8")


def _point_fields(i):
    def point(m):
        return m.points[i]
    fields = [
        Field(f"{i}.sec", lambda m: point(m).time_from_start.sec,
              lambda m, v: setattr(point(m).time_from_start, "sec", v), "i4"),
        Field(f"{i}.nanosec", lambda m: point(m).time_from_start.nanosec,
              lambda m, v: setattr(point(m).time_from_start, "nanosec", v), "u4"),
    ]
    for name in ("positions", "velocities", "accelerations"):
        fields.append(Field(f"{i}.{name}", lambda m, n=name: getattr(point(m), n),
                            lambda m, v, n=name: setattr(point(m), n, v), "f8"))
    return fields


def _joint_columns(values: np.ndarray, order) -> np.ndarray:
    """(N, n) columns in a message's order -> (N, 2) in JOINT_NAMES order, NaN where absent."""
    n = values.shape[1]
    idx = (0, 1) if order is None else order
    out = np.full((values.shape[0], 2), np.nan)
    for j, i in enumerate(idx):
        if i < n:
            out[:, j] = values[:, i]
    return out


def _ns(sec, nanosec):
    return np.asarray(sec, dtype=np.int64) * NS_PER_S + np.asarray(nanosec, dtype=np.int64)


class _Decoder:
    EXPECTED = {
        JOINT_STATES: "sensor_msgs/msg/JointState",
        EFFORT_COMMAND: "sensor_msgs/msg/JointState",
        REFERENCE: "trajectory_msgs/msg/JointTrajectory",
        DIAGNOSTICS: None,
    }

    def __init__(self):
        from rclpy.serialization import deserialize_message, serialize_message

        self._deserialize = deserialize_message
        self._serialize = serialize_message

    def run(self, messages, *, wall_time, metadata, required) -> Recording:
        counts: dict = {}
        topics: dict = {}
        expected = self.EXPECTED
        for msg in messages:
            topic = msg.topic
            counts[topic] = counts.get(topic, 0) + 1
            if topic not in expected:
                continue
            raw = topics.get(topic)
            if raw is None:
                want = expected[topic]
                if want is not None and msg.type_name != want:
                    raise SeriesError(f"{topic}: recorded as {msg.type_name}, expected {want}")
                raw = topics[topic] = _Topic(msg.type_name)
            elif msg.type_name != raw.type_name:
                raise SeriesError(f"{topic}: recorded as both {raw.type_name} "
                                  f"and {msg.type_name}")
            raw.datas.append(msg.data)
            raw.log_times.append(msg.log_time_ns)
        for topic in required:
            if not counts.get(topic):
                raise SeriesError(f"{topic}: no messages in the recording")
        empty = _Topic(None)
        t_ns, q, qdot, eff = self._joint_states(topics.get(JOINT_STATES, empty), JOINT_STATES,
                                                ("position", "velocity", "effort"))
        t_u_ns, u = self._joint_states(topics.get(EFFORT_COMMAND, empty), EFFORT_COMMAND,
                                       ("effort",))
        t_ref_ns, ref = self._reference(topics.get(REFERENCE, empty))
        aligned = [_align(t_ns, t_ref_ns, a) for a in ref]
        t_diag_ns, diagnostics = self._diagnostics(topics.get(DIAGNOSTICS, empty))
        return Recording(
            t_ns=t_ns, t=t_ns / NS_PER_S, q=q, qdot=qdot, effort_held=eff,
            t_u_ns=t_u_ns, t_u=t_u_ns / NS_PER_S, u=u,
            t_ref_ns=t_ref_ns, t_ref=t_ref_ns / NS_PER_S,
            ref_pos=ref[0], ref_vel=ref[1], ref_acc=ref[2],
            y_r=aligned[0], y_r_dot=aligned[1], y_r_ddot=aligned[2],
            t_diag_ns=t_diag_ns, t_diag=t_diag_ns / NS_PER_S, diagnostics=diagnostics,
            wall_time=wall_time, topic_counts=counts, metadata=metadata)

    # -- helpers

    def _decode(self, raw, topic, i):
        try:
            return self._deserialize(raw.datas[i], message_class(raw.type_name))
        except SeriesError:
            raise
        except Exception:  # rclpy raises RMWError (a RuntimeError) on bad CDR
            raise SeriesError(
                f"{topic}: message logged at {raw.log_times[i]} ns is not valid "
                f"CDR for {raw.type_name}") from None

    def _columns(self, raw, topic, fields):
        """Fast path: every message of one layout; None otherwise."""
        if len(raw.datas) < 2:
            return None
        self._decode(raw, topic, 0)   # one clear error for bad CDR or unknown type
        try:
            return columns(raw.datas, message_class(raw.type_name), fields,
                           self._deserialize, self._serialize)
        except Exception:  # anything unexpected: the slow path decides
            return None

    @staticmethod
    def _order(names, topic, at_ns):
        order = _order(names)
        if order == ():
            raise SeriesError(f"{topic}: message at {at_ns / NS_PER_S:.9f} s names "
                              f"{list(names)}, not {list(JOINT_NAMES)}")
        return order

    # -- topics

    def _joint_states(self, raw, topic, names):
        n = len(raw.datas)
        # every array of the message, wanted or not, so that values in the
        # others do not count as a difference in layout
        fields = _stamp_fields() + [_array_field(name, name)
                                    for name in ("position", "velocity", "effort")]
        fast = self._columns(raw, topic, fields)
        if fast is not None:
            template, cols = fast
            t_ns = _ns(cols["sec"], cols["nanosec"])
            order = self._order(template.name, topic, int(t_ns[0]))
            arrays = [_joint_columns(cols[name], order) for name in names]
        else:
            stamps, rows = [], [[] for _ in names]
            for i in range(n):
                m = self._decode(raw, topic, i)
                s = m.header.stamp
                t = s.sec * NS_PER_S + s.nanosec
                order = self._order(m.name, topic, t)
                stamps.append(t)
                for row, name in zip(rows, names):
                    row.append(_pick(getattr(m, name), order))
            t_ns = np.asarray(stamps, dtype=np.int64)
            arrays = [_pairs(r) for r in rows]
        return _sorted(t_ns, arrays)

    def _reference(self, raw):
        topic = REFERENCE
        times, tfss, pos, vel, acc = [], [], [], [], []
        fast = None
        if len(raw.datas) >= 2:
            first = self._decode(raw, topic, 0)
            fields = _stamp_fields()
            for i in range(len(first.points)):
                fields += _point_fields(i)
            fast = self._columns(raw, topic, fields)
        if fast is not None:
            template, cols = fast
            t0 = _ns(cols["sec"], cols["nanosec"])
            order = self._order(template.joint_names, topic, int(t0[0]))
            for i in range(len(template.points)):
                tfs = _ns(cols[f"{i}.sec"], cols[f"{i}.nanosec"])
                times.append(t0 + tfs)
                tfss.append(tfs)
                pos.append(_joint_columns(cols[f"{i}.positions"], order))
                vel.append(_joint_columns(cols[f"{i}.velocities"], order))
                acc.append(_joint_columns(cols[f"{i}.accelerations"], order))
        else:
            rows = ([], [], [], [], [])
            for k in range(len(raw.datas)):
                m = self._decode(raw, topic, k)
                s = m.header.stamp
                t0 = s.sec * NS_PER_S + s.nanosec
                order = self._order(m.joint_names, topic, t0)
                for point in m.points:
                    d = point.time_from_start
                    tfs = d.sec * NS_PER_S + d.nanosec
                    rows[0].append(t0 + tfs)
                    rows[1].append(tfs)
                    rows[2].append(_pick(point.positions, order))
                    rows[3].append(_pick(point.velocities, order))
                    rows[4].append(_pick(point.accelerations, order))
            times.append(np.asarray(rows[0], dtype=np.int64))
            tfss.append(np.asarray(rows[1], dtype=np.int64))
            pos.append(_pairs(rows[2]))
            vel.append(_pairs(rows[3]))
            acc.append(_pairs(rows[4]))
        if not times:
            empty = np.zeros((0, 2))
            return np.zeros(0, np.int64), [empty, empty.copy(), empty.copy()]
        t = np.concatenate(times)
        tfs = np.concatenate(tfss)
        arrays = [np.concatenate(a) for a in (pos, vel, acc)]
        # by time, then time_from_start, then arrival: keep the first of each time
        idx = np.lexsort((np.arange(len(t)), tfs, t))
        t_sorted = t[idx]
        first = np.ones(len(idx), dtype=bool)
        first[1:] = t_sorted[1:] != t_sorted[:-1]
        keep = idx[first]
        return t[keep], [a[keep] for a in arrays]

    def _diagnostics(self, raw):
        topic = DIAGNOSTICS
        n = len(raw.datas)
        if n == 0:
            return np.zeros(0, np.int64), {}
        first = self._decode(raw, topic, 0)
        stamped = hasattr(first, "name") and hasattr(first, "position")
        if not stamped and not (hasattr(first, "layout") and hasattr(first, "data")):
            raise SeriesError(f"{topic}: cannot read signals from {raw.type_name}")
        values_name = "position" if stamped else "data"
        fields = ([*_stamp_fields(), _array_field("values", "position")] if stamped
                  else [_array_field("values", "data")])
        fast = self._columns(raw, topic, fields)
        log_ns = np.asarray(raw.log_times, dtype=np.int64)
        if fast is not None:
            template, cols = fast
            t = _ns(cols["sec"], cols["nanosec"]) if stamped else log_ns
            blocks = [(_labels(template, stamped), 0, cols["values"])]
        else:
            stamps, blocks = [], []
            current, start, rows = None, 0, []
            for i in range(n):
                m = self._decode(raw, topic, i)
                if stamped:
                    s = m.header.stamp
                    stamps.append(s.sec * NS_PER_S + s.nanosec)
                labels = _labels(m, stamped)
                if labels != current:
                    if rows:
                        blocks.append((current, start, _matrix(rows, len(current))))
                    current, start, rows = labels, i, []
                rows.append(getattr(m, values_name))
            blocks.append((current, start, _matrix(rows, len(current))))
            t = np.asarray(stamps, dtype=np.int64) if stamped else log_ns
        table: dict = {}
        for labels, start, matrix in blocks:
            for c, label in enumerate(labels):
                col = table.get(label)
                if col is None:
                    col = table[label] = np.full(n, np.nan)
                if c < matrix.shape[1]:
                    col[start:start + matrix.shape[0]] = matrix[:, c]
        order = np.argsort(t, kind="stable")
        return t[order], {label: col[order] for label, col in table.items()}


def _labels(m, stamped) -> tuple:
    if stamped:
        return tuple(m.name)
    labels = tuple(dim.label for dim in m.layout.dim)
    if len(labels) != len(m.data):
        labels = tuple(f"data[{i}]" for i in range(len(m.data)))
    return labels


def _matrix(rows, width) -> np.ndarray:
    out = np.full((len(rows), width), np.nan)
    for j, row in enumerate(rows):
        k = min(len(row), width)
        out[j, :k] = row[:k]
    return out


def _pairs(rows) -> np.ndarray:
    if not rows:
        return np.zeros((0, 2))
    return np.asarray(rows, dtype=float).reshape(len(rows), 2)


def _sorted(t, arrays):
    """(t, *arrays) in time order (stable), as _joint_states returns them."""
    if len(t) > 1 and np.any(t[1:] < t[:-1]):
        order = np.argsort(t, kind="stable")
        t = t[order]
        arrays = [a[order] for a in arrays]
    return (t, *arrays)


def _align(t_ns: np.ndarray, t_ref_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (at the sorted unique times t_ref_ns) at exactly t_ns; NaN where absent."""
    out = np.full((len(t_ns), 2), np.nan)
    if len(t_ref_ns) == 0 or len(t_ns) == 0:
        return out
    i = np.searchsorted(t_ref_ns, t_ns)
    i_clip = np.minimum(i, len(t_ref_ns) - 1)
    hit = t_ref_ns[i_clip] == t_ns
    out[hit] = values[i_clip[hit]]
    return out
