"""``delayed-arm run --headless``: the cores in one Python loop, no ROS messaging.

The same plant, reference and controller cores the nodes wrap, stepped in the
order lockstep imposes (sample t_k, reference at t_k, u_k, integrate), and the
same CDR bytes the nodes publish written into the same kind of bag, so
``report`` treats both alike and the metrics agree exactly.
"""

from __future__ import annotations

import time

from adaptive_nn_controller.law import DIAGNOSTIC_LABELS, AdaptiveNNController
from delayed_arm_sim.bag import RUN_METADATA, CONFIG_METADATA, BagWriteError, BagWriter
from delayed_arm_sim.core.params import experiment_configs
from delayed_arm_sim.core.simulator import DivergenceError, PlantSimulator
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.experiment.run import INTERRUPTED, LoopOutcome, Progress, RunError
from delayed_arm_sim.ros.cdr import ClockEncoder, JointStateEncoder, JointTrajectoryEncoder
from delayed_arm_sim.ros.interfaces import (
    CLOCK,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_NAMES,
    JOINT_STATES,
    LOOP_TOPICS,
    REFERENCE,
    loop_qos,
)
from reference_gen.reference import PreviewSchedule, ReferenceTrajectory


def run_headless(tree, out, params_path, progress, stop) -> LoopOutcome:
    plant_cfg, ref_cfg, ctl_cfg = experiment_configs(tree)
    try:
        writer = BagWriter(out)
    except BagWriteError as exc:
        raise RunError(str(exc)) from None
    qos = loop_qos()
    for topic, type_name in LOOP_TOPICS.items():
        writer.add_topic(topic, type_name, qos=qos)
    writer.add_metadata(CONFIG_METADATA, {"path": "", "text": params_path.read_text()})
    bar = Progress(progress, plant_cfg.duration)
    started = time.monotonic()
    try:
        error = _loop(writer, plant_cfg, ref_cfg, ctl_cfg, bar, stop)
        code = 130 if error is INTERRUPTED else 1 if error else 0
    finally:
        wall = time.monotonic() - started
        bar.close()
        writer.add_metadata(RUN_METADATA, {"wall_time": repr(wall), "mode": "headless"})
        writer.close()
    return LoopOutcome(code, error)


def _loop(writer, plant_cfg, ref_cfg, ctl_cfg, bar, stop) -> str | None:
    """The lockstep order without messaging; the divergence message, if any."""
    plant = PlantSimulator(plant_cfg)
    reference = ReferenceTrajectory(ref_cfg)
    law = AdaptiveNNController(ctl_cfg)
    period_ns = plant_cfg.control_period_ns
    steps = plant_cfg.steps
    clock_every = plant_cfg.clock_every
    preview = ref_cfg.preview_points
    diag_every = ctl_cfg.diagnostics_every
    clock_cdr = ClockEncoder()
    state_cdr = JointStateEncoder(JOINT_NAMES)
    effort_cdr = JointStateEncoder(JOINT_NAMES, position=False, velocity=False)
    diag_cdr = JointStateEncoder(DIAGNOSTIC_LABELS, velocity=False, effort=False)
    chunk_cdr = JointTrajectoryEncoder(JOINT_NAMES, [j * period_ns for j in range(preview)])
    schedule = PreviewSchedule(period_ns, preview, ref_cfg.lookahead_ns)
    write = writer.write
    samples = {}                           # step -> (y_r, ẏ_r, ÿ_r) published, not yet used

    def publish_reference(clock_ns):
        for first in schedule.due(clock_ns):
            chunk = reference.chunk(first, preview)
            samples.update(zip(range(first, first + preview), chunk))
            write(REFERENCE, chunk_cdr.encode(first * period_ns, chunk), first * period_ns)

    publish_reference(0)                   # the node's first messages, before any /clock
    for k in range(steps):
        t_ns = k * period_ns
        if k % clock_every == 0:
            write(CLOCK, clock_cdr.encode(t_ns), t_ns)
            publish_reference(t_ns)
            if stop:
                return INTERRUPTED
            if k % 5000 == 0:
                bar.update(t_ns / NS_PER_S)
        q1, q2, v1, v2 = plant.state
        write(JOINT_STATES, state_cdr.encode(t_ns, (q1, q2), (v1, v2), plant.effort), t_ns)
        y_r, y_r_dot, _ = samples.pop(k)
        report = k % diag_every == 0
        u, diagnostics = law.step(t_ns / NS_PER_S, (q1, q2), (v1, v2), y_r, y_r_dot, report)
        write(EFFORT_COMMAND, effort_cdr.encode(t_ns, effort=u), t_ns)
        if report:
            write(DIAGNOSTICS, diag_cdr.encode(t_ns, diagnostics), t_ns)
        try:
            plant.step(*u)
        except DivergenceError as exc:
            return str(exc)
    bar.update(steps * period_ns / NS_PER_S)
    return None
