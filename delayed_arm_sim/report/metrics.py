"""The numbers of a run, from its ``Recording``: what ``metrics.json`` holds.

Definitions (docs/INTERFACES.md names the keys):

- tracking error e_k = ‖q(t_k) − y_r(t_k)‖ (Euclidean over both joints, rad)
  at the joint-state samples of the second half of the run, t_k ≥ t_end / 2
  with t_end the last joint-state stamp; y_r(t_k) is the reference point
  recorded for exactly t_k (a sample without one is left out and counted in
  ``reference_missing``).  ``rms_tracking_error`` = sqrt(mean e_k²),
  ``max_tracking_error`` = max e_k.
- ``max_abs_effort``: max |u_i| over both joints and every /effort_command;
  ``max_abs_effort_after_1s`` the same over commands stamped t ≥ 1 s (N·m).
- ``steps``: the number of /effort_command messages (one per lockstep step).
- ``sim_duration``: the simulated time the recorded commands were held,
  last command stamp + T_s − first command stamp (s); with every command
  recorded this is steps × T_s (20 s for the default run).  T_s is the most
  common spacing of the joint-state stamps (``control_period``).
- ``foreign_messages``: messages in the bag skipped as not the loop's, and
  ``refused_messages``: messages the recorder refused as not the run's (wrong
  header.frame_id, a /clock off the run's), per topic; each only when not empty.
- ``wall_time`` (s, from the bag's 'delayed_arm_sim/run' metadata) and
  ``real_time_factor`` = sim_duration / wall_time; both None when the bag has
  no wall time.
- ``tracking_window_start``: the stamp of the first sample of the second half (s).
- ``units``: key → unit of every key that has one (``UNITS``); counts and
  ratios have none.

A number that is not finite (a diverged run) is written as null.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path

import numpy as np

from delayed_arm_sim.core.timebase import NS_PER_S, ns_to_seconds
from delayed_arm_sim.interface.topics import JOINT_NAMES

METRICS_FILE = "metrics.json"
#: Commands stamped at or after this count for ``max_abs_effort_after_1s``.
AFTER_NS = 1 * NS_PER_S
#: The unit of each key by its name: (unit, exact keys, prefixes).
UNITS = (
    ("s", ("control_period", "sim_duration", "t_start", "t_end", "wall_time",
           "tracking_window_start"), ()),
    ("rad", ("max_abs_position",), ("rms_tracking_error", "max_tracking_error",
                                    "final_tracking_error")),
    ("rad/s", ("max_abs_velocity",), ()),
    ("N·m", (), ("max_abs_effort",)),
)


def tracking_error(recording) -> np.ndarray:
    """e_k = ‖q(t_k) − y_r(t_k)‖ at every joint-state sample (NaN without a reference)."""
    return np.sqrt(np.sum((recording.q - recording.y_r) ** 2, axis=1))


def second_half(recording) -> np.ndarray:
    """Mask of the joint-state samples with t_k ≥ t_end / 2 (exact, in nanoseconds)."""
    t_ns = recording.t_ns
    if len(t_ns) == 0:
        return np.zeros(0, dtype=bool)
    return 2 * t_ns >= t_ns[-1]


def _number(value):
    """A JSON-safe float: None for NaN/inf or no value."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _rms(x: np.ndarray):
    return _number(np.sqrt(np.mean(x ** 2))) if len(x) else None


def _max(x: np.ndarray):
    return _number(np.max(x)) if len(x) else None


def _last_finite(x: np.ndarray):
    finite = x[np.isfinite(x)]
    return _number(finite[-1]) if len(finite) else None


def compute_metrics(recording) -> dict:
    """metrics.json's content for a ``Recording`` (plain Python numbers)."""
    rec = recording
    m: dict = {}
    period_ns = rec.control_period_ns
    m["control_period"] = None if period_ns is None else ns_to_seconds(period_ns)

    # -- steps and time
    steps = int(len(rec.t_u_ns))
    m["steps"] = steps
    if steps:
        span_ns = int(rec.t_u_ns[-1] - rec.t_u_ns[0]) + (period_ns or 0)
        m["sim_duration"] = ns_to_seconds(span_ns)
    else:
        m["sim_duration"] = 0.0
    m["joint_state_samples"] = int(len(rec.t_ns))
    m["t_start"] = float(rec.t[0]) if len(rec.t) else None
    m["t_end"] = float(rec.t[-1]) if len(rec.t) else None
    m["unmatched_joint_states"] = int(np.count_nonzero(~np.isin(rec.t_ns, rec.t_u_ns)))
    m["unmatched_commands"] = int(np.count_nonzero(~np.isin(rec.t_u_ns, rec.t_ns)))
    wall = rec.wall_time
    m["wall_time"] = _number(wall)
    m["real_time_factor"] = (_number(m["sim_duration"] / wall)
                             if wall is not None and wall > 0 else None)

    # -- tracking, second half of the run
    window = second_half(rec)
    has_ref = np.all(np.isfinite(rec.y_r), axis=1)
    used = window & has_ref
    e = tracking_error(rec)[used]
    m["tracking_window_start"] = ns_to_seconds(int(rec.t_ns[window][0])) if window.any() \
        else None
    m["tracking_samples"] = int(np.count_nonzero(used))
    m["reference_missing"] = int(np.count_nonzero(~has_ref))
    m["rms_tracking_error"] = _rms(e)
    m["max_tracking_error"] = _max(e)
    per_joint = np.abs(rec.q - rec.y_r)[used]
    for j, joint in enumerate(JOINT_NAMES):
        m[f"rms_tracking_error_{joint}"] = _rms(per_joint[:, j])
        m[f"max_tracking_error_{joint}"] = _max(per_joint[:, j])
    m["final_tracking_error"] = _last_finite(tracking_error(rec)[has_ref])

    # -- effort
    u_abs = np.abs(rec.u)
    after = rec.t_u_ns >= AFTER_NS
    m["max_abs_effort"] = _max(u_abs.reshape(-1))
    m["max_abs_effort_after_1s"] = _max(u_abs[after].reshape(-1))
    for j, joint in enumerate(JOINT_NAMES):
        m[f"max_abs_effort_{joint}"] = _max(u_abs[:, j])
        m[f"max_abs_effort_after_1s_{joint}"] = _max(u_abs[after, j])

    # -- boundedness of the states (Figure 2)
    m["max_abs_position"] = _max(np.abs(rec.q).reshape(-1))
    m["max_abs_velocity"] = _max(np.abs(rec.qdot).reshape(-1))

    # -- NN weights, from the diagnostics when recorded
    for label in ("W1_norm", "W2_norm"):
        series = rec.diagnostics.get(label)
        if series is not None:
            m[f"final_{label}"] = _last_finite(series)
            m[f"max_{label}"] = _max(series[np.isfinite(series)])
    m["diagnostics_labels"] = sorted(rec.diagnostics)

    m["topic_counts"] = {topic: int(n) for topic, n in sorted(rec.topic_counts.items())}
    # skipped as not the loop's (other joints, a stamp taken twice, another run's
    # header.frame_id), and refused by the recorder as not the run's (never recorded)
    for key, counts in (("foreign_messages", rec.foreign_messages),
                        ("refused_messages", rec.refused_messages)):
        if counts:
            m[key] = {topic: int(n) for topic, n in sorted(counts.items())}
    m["truncated"] = bool(rec.truncated)
    if rec.damaged_chunks:       # report --recover read every other chunk
        m["damaged_chunks"] = int(rec.damaged_chunks)
    if rec.truncated or rec.damaged_chunks:
        m["bag_note"] = rec.note
    m["units"] = {key: unit for key in m for unit, exact, prefixes in UNITS
                  if key in exact or key.startswith(prefixes)}
    return m


@contextlib.contextmanager
def written_beside(path):
    """A file beside ``path`` to write, renamed onto ``path`` once written: a
    full disk leaves ``path`` as it was, never truncated."""
    path = Path(path)
    part = path.with_name(f".{path.name}.part-{os.getpid()}")
    try:
        yield part
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)


def write_metrics(path, metrics: dict) -> Path:
    """Write metrics as JSON (sorted keys, indent 2, non-finite numbers as null)."""
    text = json.dumps(metrics, sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False)
    with written_beside(path) as part:
        part.write_text(text + "\n", encoding="utf-8")
    return Path(path)
