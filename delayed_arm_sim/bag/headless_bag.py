"""The bag of a headless run, written from the run's arrays at once.

``write_headless_bag`` writes the messages the nodes would have published, in
the order the lockstep graph publishes them, byte for byte those of the
nodes' encoders (``interface/cdr.py``): /clock every ``clock_every`` samples, the
/reference chunks on the reference node's ``PreviewSchedule`` (the first ones
before any /clock, then after the /clock that makes them due, reaching
``lookahead`` past it, so beyond the last sample), /joint_states and
/effort_command for every sample, /controller/diagnostics on every
``diagnostics_every``-th, and the relays' delayed copies where the run had
relays (``/feedback_delay/joint_states``, ``/command_delay/effort_command``:
``result.feedback``, ``result.command``); log time = stamp; header.frame_id the
run's ``run_id``, as the nodes write it.  Every topic's messages are
encoded as one numpy column and written with ``BagWriter.write_columns``.

No ROS import.
"""

from __future__ import annotations

import time

import numpy as np

from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA
from delayed_arm_sim.bag.writer import COLUMNS_CHUNK_SIZE, BagWriter
from delayed_arm_sim.interface.cdr import ClockEncoder, JointStateEncoder, JointTrajectoryEncoder
from delayed_arm_sim.interface.topics import (
    CLOCK,
    COMMAND_DELAYED,
    DELAYED_TOPICS,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    FEEDBACK_DELAYED,
    JOINT_NAMES,
    JOINT_STATES,
    LOOP_QOS,
    LOOP_TOPICS,
    REFERENCE,
)

#: Write order within one step k: sort key k * _SLOTS + slot.
_SLOTS = 8
(_FIRST_REFERENCE, _CLOCK, _REFERENCE, _STATE, _FEEDBACK, _COMMAND, _COMMAND_DELAYED,
 _DIAGNOSTICS) = range(_SLOTS)


def reference_chunks(n_samples: int, period_ns: int, clock_every: int, points: int,
                     lookahead_ns: int):
    """(first step of each /reference chunk, its write-order key).

    The node's ``PreviewSchedule``: chunks of ``points`` steps, published until
    they reach ``lookahead`` past the latest /clock; the ones due at t = 0
    before the first /clock.
    """
    clock_steps = np.arange(0, n_samples, clock_every, dtype=np.int64)
    clock_ns = clock_steps * period_ns
    horizon = (int(clock_ns[-1]) if len(clock_ns) else 0) + lookahead_ns
    count = -(-horizon // (points * period_ns))          # chunks with first * T_s < horizon
    firsts = np.arange(count, dtype=np.int64) * points
    # the first /clock that makes a chunk due: clock_ns > first * T_s - lookahead
    at = np.searchsorted(clock_ns, firsts * period_ns - lookahead_ns, side="right")
    # at == 0: due at t = 0, before any /clock (the node's first messages)
    keys = np.where(at == 0, _FIRST_REFERENCE,
                    clock_steps[np.clip(at, 0, max(len(clock_steps) - 1, 0))] * _SLOTS
                    + _REFERENCE) if len(clock_steps) else np.full(count, _FIRST_REFERENCE)
    return firsts, keys


def _reference_samples(result, ref_cfg, last_step: int):
    """(y_r, ẏ_r, ÿ_r) for steps 0 .. last_step − 1: the run's own up to its last
    sample, then from the reference (the node's function) for the preview beyond."""
    n = len(result.t_ns)
    arrays = [np.asarray(a, dtype=np.float64)[:n] for a in
              (result.y_r, result.y_r_dot, result.y_r_ddot)]
    if last_step > n:
        from reference_gen.reference import ReferenceTrajectory

        tail = np.asarray(ReferenceTrajectory(ref_cfg).chunk(n, last_step - n),
                          dtype=np.float64)                    # (steps, 3, 2)
        arrays = [np.concatenate([a, tail[:, i]]) for i, a in enumerate(arrays)]
    return arrays


def headless_columns(result, plant_cfg, ref_cfg):
    """The bag's messages as ``BagWriter.write_columns`` columns."""
    period_ns = plant_cfg.control_period_ns
    frame_id = plant_cfg.run_id
    t_ns = np.asarray(result.t_ns, dtype=np.int64)
    n = len(t_ns)
    steps = t_ns // period_ns
    columns = []

    clock_every = plant_cfg.clock_every
    clock_t = t_ns[::clock_every]
    columns.append((CLOCK, clock_t, ClockEncoder().encode_column(clock_t),
                    steps[::clock_every] * _SLOTS + _CLOCK))

    points = ref_cfg.preview_points
    firsts, keys = reference_chunks(n, period_ns, clock_every, points, ref_cfg.lookahead_ns)
    chunk_cdr = JointTrajectoryEncoder(JOINT_NAMES, [j * period_ns for j in range(points)],
                                       frame_id=frame_id)
    last = int(firsts[-1]) + points if len(firsts) else 0
    y, yd, ydd = _reference_samples(result, ref_cfg, last)
    shape = (len(firsts), points, len(JOINT_NAMES))
    ref_t = firsts * period_ns
    columns.append((REFERENCE, ref_t, chunk_cdr.encode_column(
        ref_t, y[:last].reshape(shape), yd[:last].reshape(shape), ydd[:last].reshape(shape)),
        keys))

    state_cdr = JointStateEncoder(JOINT_NAMES, frame_id=frame_id)
    columns.append((JOINT_STATES, t_ns,
                    state_cdr.encode_column(t_ns, result.q, result.qdot, result.effort_held),
                    steps * _SLOTS + _STATE))
    effort_cdr = JointStateEncoder(JOINT_NAMES, position=False, velocity=False,
                                   frame_id=frame_id)
    columns.append((EFFORT_COMMAND, t_ns, effort_cdr.encode_column(t_ns, effort=result.u),
                    steps * _SLOTS + _COMMAND))
    feedback = getattr(result, "feedback", None)
    if feedback is not None:                 # [q, q̇, effort] the controller was given
        f = np.asarray(feedback)
        columns.append((FEEDBACK_DELAYED, t_ns,
                        state_cdr.encode_column(t_ns, f[:, 0:2], f[:, 2:4], f[:, 4:6]),
                        steps * _SLOTS + _FEEDBACK))
    command = getattr(result, "command", None)
    if command is not None:                  # the torque the plant was given
        columns.append((COMMAND_DELAYED, t_ns,
                        effort_cdr.encode_column(t_ns, effort=np.asarray(command)),
                        steps * _SLOTS + _COMMAND_DELAYED))

    diag_t = np.asarray(result.diagnostics_t_ns, dtype=np.int64)
    diag_cdr = JointStateEncoder(result.diagnostic_labels, velocity=False, effort=False,
                                 frame_id=frame_id)
    columns.append((DIAGNOSTICS, diag_t,
                    diag_cdr.encode_column(diag_t, position=np.asarray(result.diagnostics)),
                    diag_t // period_ns * _SLOTS + _DIAGNOSTICS))
    return columns


def write_headless_bag(out, result, plant_cfg, ref_cfg, ctl_cfg, params_text: str,
                       wall_time: float, chunk_size: int = COLUMNS_CHUNK_SIZE
                       ) -> tuple[BagWriter, float]:
    """Write the bag of a headless run (``result``: the arrays of ``SimulationResult``)
    into the new directory ``out``; the closed writer (for its counts) and the
    wall time it recorded.

    ``wall_time`` is the loop's; the bag records it plus the time spent writing,
    so a bag's real-time factor is that of the whole run.  Raises
    ``BagWriteError`` (one line) if the bag cannot be written.
    """
    started = time.monotonic()
    writer = BagWriter(out, chunk_size=chunk_size)
    try:
        columns = headless_columns(result, plant_cfg, ref_cfg)
        for topic in [*LOOP_TOPICS, *(c[0] for c in columns if c[0] in DELAYED_TOPICS)]:
            writer.add_topic(topic, {**LOOP_TOPICS, **DELAYED_TOPICS}[topic], qos=LOOP_QOS)
        writer.add_metadata(CONFIG_METADATA, {"path": "", "text": params_text})
        writer.write_columns(columns)
        wall = wall_time + (time.monotonic() - started)
        writer.add_metadata(RUN_METADATA, {"wall_time": repr(wall), "mode": "headless"})
    finally:
        writer.close()
    return writer, wall
