"""A recording of the loop topics as numpy time series (``load_recording``).

/joint_states gives ``t``, ``q``, ``qdot``, ``effort_held``; /effort_command
``t_u``, ``u``; /reference every point of every message at header.stamp +
time_from_start, deduplicated by time (the smaller time_from_start wins), as
``t_ref``, ``ref_pos``, ``ref_vel``, ``ref_acc``, and aligned to the
joint-state times by exact nanoseconds as ``y_r``, ``y_r_dot``, ``y_r_ddot``
(NaN where no point names that time); /controller/diagnostics ``t_diag`` and
``diagnostics`` (label -> array, NaN where a message lacks the label).  Times
are kept as int64 ns (``*_ns``) and float s.  A loop message names exactly
``JOINT_NAMES``, in that order (others are skipped and counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA
from delayed_arm_sim.core.timebase import NS_PER_S, ns_to_seconds, seconds_to_ns
from delayed_arm_sim.interface import cdr
from delayed_arm_sim.interface.topics import (
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_STATES,
    JOINT_NAMES,
    REFERENCE,
)

#: Topics a report cannot do without.
REQUIRED_TOPICS = (JOINT_STATES, EFFORT_COMMAND, REFERENCE)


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
    damaged_chunks: int = 0                           # chunks of the file skipped as unreadable
    foreign_messages: dict = field(default_factory=dict)  # topic -> messages skipped as
    #                           not the loop's (other joints, a stamp already taken,
    #                           another run's header.frame_id)
    refused_messages: dict = field(default_factory=dict)  # topic -> messages the recorder
    #                           refused as not the run's (its 'delayed_arm_sim/run' record)

    @classmethod
    def from_messages(cls, messages, *, wall_time=None, metadata=None,
                      required=REQUIRED_TOPICS, grid_ns: int | None = None,
                      run_id: str | None = None) -> "Recording":
        """Series from an iterable of ``BagMessage`` (topic, type_name, log_time_ns, data).

        Messages that are not the loop's are skipped and counted per topic in
        ``foreign_messages``: /joint_states and /effort_command naming other
        joints, repeating a stamp (the first, or the first with finite values,
        is kept) or, given the control period ``grid_ns``, stamped off its grid;
        /reference naming other joints; and, given the run's ``run_id``, every
        message with a header whose frame_id is another.
        """
        return _Decoder(grid_ns, run_id).run(messages, wall_time=wall_time,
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
                                        metadata=metadata, required=required,
                                        grid_ns=control_period_from_metadata(metadata),
                                        run_id=run_id_from_metadata(metadata))
    recording.refused_messages = refused_from_metadata(metadata)
    recording.topic_counts = {topic: count for topic, (_, count) in bag.topics.items()}
    recording.truncated = bool(getattr(bag, "truncated", False))
    recording.damaged_chunks = len(getattr(bag, "damaged", None) or ())
    recording.note = getattr(bag, "note", None)
    return recording


def _config(metadata: dict):
    """The parameter YAML the bag holds ('delayed_arm_sim/config'), parsed; None if
    absent or not YAML."""
    import yaml

    text = metadata.get(CONFIG_METADATA, {}).get("text")
    try:
        return yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        return None


def run_id_from_metadata(metadata: dict) -> str | None:
    """The run id (``/**.run_id``) of the bag's parameter YAML; None if it has none
    (a bag of nodes started alone, or from before run ids: nothing is checked)."""
    try:
        run_id = _config(metadata)["/**"]["ros__parameters"]["run_id"]
    except (TypeError, KeyError):
        return None
    return run_id if isinstance(run_id, str) and run_id else None


def refused_from_metadata(metadata: dict) -> dict:
    """``refused`` of the 'delayed_arm_sim/run' record (topic -> messages the
    recorder refused), the non-zero counts; {} if absent or unreadable."""
    import json

    try:
        refused = json.loads(metadata.get(RUN_METADATA, {}).get("refused") or "{}")
        return {str(topic): int(n) for topic, n in refused.items() if int(n) > 0}
    except (ValueError, TypeError, AttributeError):
        return {}


def control_period_from_metadata(metadata: dict) -> int | None:
    """T_s (ns) of the parameter YAML the bag holds ('delayed_arm_sim/config'), None if
    absent or unreadable (then stamps are not checked against a grid)."""
    tree = _config(metadata)
    try:
        periods = {section["ros__parameters"]["control_period"]
                   for name, section in tree.items()
                   if name in ("/**", "plant", "/plant")
                   and "control_period" in (section.get("ros__parameters") or {})}
    except (AttributeError, TypeError, KeyError):
        return None
    if len(periods) != 1:
        return None
    (period,) = periods
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not period > 0:
        return None
    ns = seconds_to_ns(period)
    return ns if ns > 0 and abs(ns - period * NS_PER_S) < 1e-3 else None


def wall_time_from_metadata(metadata: dict) -> float | None:
    """``wall_time`` (s) of the 'delayed_arm_sim/run' record, None if absent or not a number."""
    text = metadata.get(RUN_METADATA, {}).get("wall_time")
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) and value >= 0 else None


# ---------------------------------------------------------------- decoding
#
# What this package writes: plain CDR (``interface/cdr.py``), a topic's messages
# of one layout decoded as numpy columns at once.  Anything else is refused in
# one line naming the topic.

JOINT_STATE = "sensor_msgs/msg/JointState"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
_ARRAYS = ("position", "velocity", "effort")


class _Topic:
    """The raw messages of one topic, in log-time order."""

    def __init__(self, type_name):
        self.type_name = type_name
        self.datas = []
        self.log_times = []


def _field(column: np.ndarray, name: str) -> np.ndarray:
    """A decoded column's field as (N, count) float64."""
    values = column[name]
    return np.asarray(values, dtype=np.float64).reshape(len(column), -1)


def _layouts(raw, topic, layout_of):
    """Every message of the topic decoded as columns, one per layout:
    [(layout, column, rows)]; ``SeriesError`` for a message not in plain CDR as
    this package writes it."""
    left = np.arange(len(raw.datas))
    found = []
    while len(left):
        first = int(left[0])
        try:
            layout = layout_of(raw.datas[first])
        except cdr.DECODE_ERRORS:
            layout = None
        column = None if layout is None else layout.decode_column(
            [raw.datas[i] for i in left.tolist()])
        if column is None or len(column.rows) == 0 or column.rows[0] != 0:
            raise SeriesError(f"{topic}: message logged at {raw.log_times[first]} ns is not "
                              f"valid CDR for {raw.type_name} as this package writes it")
        rows = left[column.rows]
        found.append((layout, column.values, rows))
        left = np.setdiff1d(left, rows, assume_unique=True)
    return found


class _Decoder:
    EXPECTED = {
        JOINT_STATES: JOINT_STATE,
        EFFORT_COMMAND: JOINT_STATE,
        REFERENCE: JOINT_TRAJECTORY,
        DIAGNOSTICS: JOINT_STATE,
    }

    def __init__(self, grid_ns: int | None = None, run_id: str | None = None):
        self.foreign: dict = {}           # topic -> messages skipped as not the loop's
        self.grid_ns = grid_ns            # T_s: loop stamps are multiples of it
        self.run_id = run_id or None      # the run's header.frame_id (None: not checked)

    def _other_run(self, layout) -> bool:
        """Whether a layout's messages carry another run's header.frame_id."""
        return self.run_id is not None and layout.frame_id != self.run_id

    def _loops(self, layout) -> bool:
        """Whether a layout's messages are the loop's: its joints, its run."""
        return layout.names == JOINT_NAMES and not self._other_run(layout)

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
                if msg.type_name != want:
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
            t_ns=t_ns, t=ns_to_seconds(t_ns), q=q, qdot=qdot, effort_held=eff,
            t_u_ns=t_u_ns, t_u=ns_to_seconds(t_u_ns), u=u,
            t_ref_ns=t_ref_ns, t_ref=ns_to_seconds(t_ref_ns),
            ref_pos=ref[0], ref_vel=ref[1], ref_acc=ref[2],
            y_r=aligned[0], y_r_dot=aligned[1], y_r_ddot=aligned[2],
            t_diag_ns=t_diag_ns, t_diag=ns_to_seconds(t_diag_ns), diagnostics=diagnostics,
            wall_time=wall_time, topic_counts=counts, metadata=metadata,
            foreign_messages={k: v for k, v in self.foreign.items() if v})

    # -- helpers

    def _skip(self, topic, count=1):
        self.foreign[topic] = self.foreign.get(topic, 0) + count

    # -- topics

    def _joint_states(self, raw, topic, names):
        n = len(raw.datas)
        t_ns = np.zeros(n, dtype=np.int64)
        arrays = {name: np.full((n, 2), np.nan) for name in names}
        keep = np.ones(n, dtype=bool)
        for layout, column, rows in _layouts(raw, topic, cdr.layout_of_joint_state):
            sizes = dict(zip(_ARRAYS, layout.sizes))
            if not self._loops(layout) or any(sizes[name] not in (0, 2) for name in names):
                keep[rows] = False
                continue
            t_ns[rows] = cdr.stamps_ns(column)
            for name in names:
                if sizes[name]:
                    arrays[name][rows] = _field(column, name)
        grid = self.grid_ns
        if grid:                                 # a stamp between two steps of the run
            keep &= t_ns % grid == 0
        finite = np.all([np.isfinite(a).all(axis=1) for a in arrays.values()], axis=0)
        keep &= self._first_of_each_stamp(t_ns, keep, finite)
        if not keep.all():
            self._skip(topic, int((~keep).sum()))
        return _sorted(t_ns[keep], [arrays[name][keep] for name in names])

    @staticmethod
    def _first_of_each_stamp(t_ns, keep, finite):
        """False for a message whose stamp another kept message of the topic has that
        came earlier, or that holds only finite values where this one does not."""
        idx = np.flatnonzero(keep)
        order = idx[np.lexsort((idx, ~finite[idx], t_ns[idx]))]
        later = np.zeros(len(t_ns), dtype=bool)
        same = t_ns[order][1:] == t_ns[order][:-1]
        later[order[1:][same]] = True
        return ~later

    def _reference(self, raw):
        topic = REFERENCE
        times, tfss, pos, vel, acc, arrival = [], [], [], [], [], []
        skipped = 0
        for layout, column, rows in _layouts(raw, topic, cdr.layout_of_joint_trajectory):
            if not self._loops(layout):
                skipped += len(rows)
                continue
            t0 = cdr.stamps_ns(column)
            for j in range(layout.points):
                tfs = cdr.stamps_ns(column, f"p{j}.")
                times.append(t0 + tfs)
                tfss.append(tfs)
                arrival.append(rows * (1 << 20) + j)
                pos.append(_field(column, f"p{j}.positions"))
                vel.append(_field(column, f"p{j}.velocities"))
                acc.append(_field(column, f"p{j}.accelerations"))
        if skipped:
            self._skip(topic, skipped)
        if not times:
            empty = np.zeros((0, 2))
            return np.zeros(0, np.int64), [empty, empty.copy(), empty.copy()]
        t = np.concatenate(times)
        tfs = np.concatenate(tfss)
        arrays = [np.concatenate(a) for a in (pos, vel, acc)]
        # by time, then time_from_start, then arrival: keep the first of each time
        idx = np.lexsort((np.concatenate(arrival), tfs, t))
        t_sorted = t[idx]
        first = np.ones(len(idx), dtype=bool)
        first[1:] = t_sorted[1:] != t_sorted[:-1]
        keep = idx[first]
        return t[keep], [a[keep] for a in arrays]

    def _diagnostics(self, raw):
        n = len(raw.datas)
        if n == 0:
            return np.zeros(0, np.int64), {}
        t = np.zeros(n, dtype=np.int64)
        keep = np.ones(n, dtype=bool)
        table: dict = {}
        for layout, column, rows in _layouts(raw, DIAGNOSTICS, cdr.layout_of_joint_state):
            if self._other_run(layout):
                keep[rows] = False
                continue
            t[rows] = cdr.stamps_ns(column)
            values = _field(column, "position") if layout.sizes[0] else np.zeros((len(rows), 0))
            for c, label in enumerate(layout.names):
                col = table.setdefault(label, np.full(n, np.nan))
                if c < values.shape[1]:
                    col[rows] = values[:, c]
        if not keep.all():
            self._skip(DIAGNOSTICS, int((~keep).sum()))
        order = np.flatnonzero(keep)[np.argsort(t[keep], kind="stable")]
        return t[order], {label: col[order] for label, col in table.items()}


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
