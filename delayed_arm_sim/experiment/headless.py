"""``delayed-arm run --headless``: the compiled closed loop, no ROS messaging.

``core.closed_loop.simulate`` runs the loop in the order lockstep imposes
(sample t_k, reference at t_k, u_k, integrate) with the same compiled steps
the nodes call, and hands back arrays.  From them this module writes

- with a bag (``run --headless``): the same messages the nodes publish, into
  the same kind of bag, so ``report`` treats both alike and the metrics agree
  exactly;
- without (``run --headless --no-bag``): ``metrics.json`` (and the figures)
  straight from the arrays, computed by ``metrics.compute_metrics`` on a
  ``series.Recording`` built from them, the very definitions ``report`` uses.

``evaluate(tree, duration)`` is the same run for a sweep: the metrics as a
dict, plus ``status`` and ``error``.  Nothing here imports rclpy.  The wall
time is the loop's: the kernel is compiled (or loaded from its cache) by a
one-step run before the clock starts (``bench`` measures that start-up as
``start_s``).
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np

from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
from delayed_arm_sim.core.closed_loop import SimulationResult, simulate
from delayed_arm_sim.core.params import ParameterError, experiment_configs
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.experiment.run import INTERRUPTED, LoopOutcome, Progress, RunError
from delayed_arm_sim.ros.interfaces import (
    CLOCK,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    LOOP_TOPICS,
    REFERENCE,
)


def run_headless(tree, out, params_path, progress, stop, *, bag: bool = True,
                 report: bool = True) -> LoopOutcome:
    """The run; with ``bag`` false, metrics.json (and the figures if ``report``)
    in ``out`` (the outcome carries the metrics)."""
    plant_cfg, ref_cfg, ctl_cfg = experiment_configs(tree)
    simulate(plant_cfg, ref_cfg, ctl_cfg, steps=1)   # compile or load the kernel: not timed
    bar = Progress(progress, plant_cfg.duration)
    started = time.monotonic()
    try:
        result = simulate(plant_cfg, ref_cfg, ctl_cfg, progress=bar.update,
                          stop=lambda: bool(stop))
        wall = time.monotonic() - started
    finally:
        bar.close()
    error = INTERRUPTED if result.interrupted else result.error
    code = 130 if result.interrupted else 1 if result.error else 0
    if bag:
        write_headless_bag(out, result, plant_cfg, ref_cfg, ctl_cfg,
                           Path(params_path).read_text(), wall)
        return LoopOutcome(code, error)
    from delayed_arm_sim.experiment.metrics import compute_metrics, write_metrics
    from delayed_arm_sim.experiment.layout import METRICS_FILE
    recording = recording_from_result(result, plant_cfg, ref_cfg, wall)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        metrics = compute_metrics(recording)
        write_metrics(out / METRICS_FILE, metrics)
        if report:
            from delayed_arm_sim.experiment.figures import write_figures
            write_figures(recording, out)
    except OSError as exc:
        raise RunError(f"cannot write into {exc.filename or out}: "
                       f"{exc.strerror or type(exc).__name__}") from None
    return LoopOutcome(code, error, metrics)


def evaluate(tree: dict, duration: float) -> dict:
    """metrics.json's keys for ``duration`` simulated s of the parameter tree
    (``params.parameter_tree`` form, checked by ``experiment_configs``), with
    ``status`` ("ok" | "diverged") and ``error`` (the guard's one line or None).
    A bad parameter raises ``ParameterError``."""
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) \
            or not duration > 0 or not np.isfinite(duration):
        raise ParameterError(f"duration: must be a positive number of seconds, got {duration!r}")
    tree = copy.deepcopy(tree)
    try:
        tree["plant"]["duration"] = float(duration)
    except (KeyError, TypeError):
        raise ParameterError("plant: the parameter tree has no plant section") from None
    plant_cfg, ref_cfg, ctl_cfg = experiment_configs(tree)
    if plant_cfg.steps < 1:
        raise ParameterError(f"duration: must be at least one control period "
                             f"({plant_cfg.control_period_ns / 1e9:g} s), got {duration!r}")
    simulate(plant_cfg, ref_cfg, ctl_cfg, steps=1)   # compile or load the kernel: not timed
    started = time.monotonic()
    result = simulate(plant_cfg, ref_cfg, ctl_cfg)
    wall = time.monotonic() - started
    from delayed_arm_sim.experiment.metrics import compute_metrics
    metrics = compute_metrics(recording_from_result(result, plant_cfg, ref_cfg, wall))
    metrics["status"] = "diverged" if result.error else "ok"
    metrics["error"] = result.error
    return metrics


# ---------------------------------------------------------------- the arrays as a recording


def topic_counts(result: SimulationResult, plant_cfg, ref_cfg) -> dict:
    """The messages a bag of this run holds per topic (what ``write_headless_bag``
    writes, and the nodes publish)."""
    n = result.steps
    period_ns = result.control_period_ns
    clock_every = plant_cfg.clock_every
    last_clock_ns = ((n - 1) // clock_every) * clock_every * period_ns if n else 0
    horizon = last_clock_ns + ref_cfg.lookahead_ns
    chunk_ns = ref_cfg.preview_points * period_ns
    return {CLOCK: (n + clock_every - 1) // clock_every, JOINT_STATES: n,
            REFERENCE: (horizon + chunk_ns - 1) // chunk_ns, EFFORT_COMMAND: n,
            DIAGNOSTICS: len(result.diagnostics_t_ns)}


def recording_from_result(result: SimulationResult, plant_cfg, ref_cfg,
                          wall_time: float | None):
    """A ``series.Recording`` of the arrays, as ``report`` would read it from the
    bag (the reference as its samples on the control grid)."""
    from delayed_arm_sim.experiment.series import Recording
    t_ns = result.t_ns
    t = t_ns / NS_PER_S
    return Recording(
        t_ns=t_ns, t=t, q=result.q, qdot=result.qdot, effort_held=result.effort_held,
        t_u_ns=t_ns, t_u=t, u=result.u,
        t_ref_ns=t_ns, t_ref=t, ref_pos=result.y_r, ref_vel=result.y_r_dot,
        ref_acc=result.y_r_ddot, y_r=result.y_r, y_r_dot=result.y_r_dot,
        y_r_ddot=result.y_r_ddot,
        t_diag_ns=result.diagnostics_t_ns, t_diag=result.diagnostics_t_ns / NS_PER_S,
        diagnostics={label: result.diagnostics[:, i]
                     for i, label in enumerate(DIAGNOSTIC_LABELS)},
        wall_time=wall_time, topic_counts=topic_counts(result, plant_cfg, ref_cfg))


# ---------------------------------------------------------------- the bag


def write_bag_by_message(out, result: SimulationResult, plant_cfg, ref_cfg, ctl_cfg,
                         params_text: str, wall_time: float) -> None:
    """The bag of a headless run, message by message with the nodes' encoders,
    in the order the loop publishes them.  ``wall_time`` is the loop's; the
    bag records it plus the time spent writing."""
    from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA, BagWriteError, BagWriter
    from delayed_arm_sim.ros.cdr import ClockEncoder, JointStateEncoder, JointTrajectoryEncoder
    from delayed_arm_sim.ros.interfaces import loop_qos
    from reference_gen.reference import PreviewSchedule, ReferenceTrajectory

    started = time.monotonic()
    try:
        writer = BagWriter(out)
    except BagWriteError as exc:
        raise RunError(str(exc)) from None
    try:
        qos = loop_qos()
    except ImportError:                   # no rclpy here: the writer's default profile
        qos = None
    for topic, type_name in LOOP_TOPICS.items():
        writer.add_topic(topic, type_name, qos=qos)
    writer.add_metadata(CONFIG_METADATA, {"path": "", "text": params_text})
    try:
        period_ns = result.control_period_ns
        preview = ref_cfg.preview_points
        clock_every = plant_cfg.clock_every
        diag_every = ctl_cfg.diagnostics_every
        reference = ReferenceTrajectory(ref_cfg)
        schedule = PreviewSchedule(period_ns, preview, ref_cfg.lookahead_ns)
        clock_cdr = ClockEncoder()
        state_cdr = JointStateEncoder(JOINT_NAMES)
        effort_cdr = JointStateEncoder(JOINT_NAMES, position=False, velocity=False)
        diag_cdr = JointStateEncoder(DIAGNOSTIC_LABELS, velocity=False, effort=False)
        chunk_cdr = JointTrajectoryEncoder(JOINT_NAMES, [j * period_ns for j in range(preview)])
        write = writer.write

        def publish_reference(clock_ns):
            for first in schedule.due(clock_ns):
                write(REFERENCE, chunk_cdr.encode(first * period_ns,
                                                  reference.chunk(first, preview)),
                      first * period_ns)

        q, qdot = result.q.tolist(), result.qdot.tolist()
        effort, u = result.effort_held.tolist(), result.u.tolist()
        diagnostics = result.diagnostics.tolist()
        publish_reference(0)              # the node's first messages, before any /clock
        for k in range(result.steps):
            t_ns = k * period_ns
            if k % clock_every == 0:
                write(CLOCK, clock_cdr.encode(t_ns), t_ns)
                publish_reference(t_ns)
            write(JOINT_STATES, state_cdr.encode(t_ns, q[k], qdot[k], effort[k]), t_ns)
            write(EFFORT_COMMAND, effort_cdr.encode(t_ns, effort=u[k]), t_ns)
            if k % diag_every == 0:
                write(DIAGNOSTICS, diag_cdr.encode(t_ns, diagnostics[k // diag_every]), t_ns)
    finally:
        wall = wall_time + (time.monotonic() - started)
        writer.add_metadata(RUN_METADATA, {"wall_time": repr(wall), "mode": "headless"})
        writer.close()


try:                                     # the array encoder, where the bag package has it
    from delayed_arm_sim.bag.headless_bag import write_headless_bag
except ImportError:
    write_headless_bag = write_bag_by_message
