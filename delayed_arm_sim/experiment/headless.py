"""``delayed-arm run --headless``: the cores in one Python loop, no ROS messaging.

The same plant, reference and controller cores the nodes wrap, stepped in the
order lockstep imposes (sample t_k, reference at t_k, u_k, integrate), and the
same CDR bytes the nodes publish written into the same kind of bag, so
``report`` treats both alike and the metrics agree exactly.
"""

from __future__ import annotations

import time

from adaptive_nn_controller.baselines import make_law
from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
from delayed_arm_sim.bag import RUN_METADATA, CONFIG_METADATA, BagWriteError, BagWriter
from delayed_arm_sim.core.params import experiment_configs, transport_delay_configs
from delayed_arm_sim.core.transport_delay import TransportDelay
from delayed_arm_sim.core.simulator import DivergenceError, PlantSimulator
from delayed_arm_sim.core.timebase import NS_PER_S
from delayed_arm_sim.experiment.run import INTERRUPTED, LoopOutcome, Progress, RunError
from delayed_arm_sim.ros.cdr import ClockEncoder, JointStateEncoder, JointTrajectoryEncoder
from delayed_arm_sim.ros.interfaces import (
    CLOCK,
    COMMAND_DELAYED,
    DELAY_ROUTES,
    DELAYED_TOPICS,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    FEEDBACK_DELAYED,
    JOINT_NAMES,
    JOINT_STATES,
    LOOP_TOPICS,
    REFERENCE,
    loop_qos,
)
from reference_gen.reference import PreviewSchedule, ReferenceTrajectory


def run_headless(tree, out, params_path, progress, stop) -> LoopOutcome:
    plant_cfg, ref_cfg, ctl_cfg = experiment_configs(tree)
    relays = transport_delay_configs(tree)
    try:
        writer = BagWriter(out)
    except BagWriteError as exc:
        raise RunError(str(exc)) from None
    qos = loop_qos()
    for topic, type_name in LOOP_TOPICS.items():
        writer.add_topic(topic, type_name, qos=qos)
    for name in relays:
        delayed = DELAY_ROUTES[name][1]
        writer.add_topic(delayed, DELAYED_TOPICS[delayed], qos=qos)
    writer.add_metadata(CONFIG_METADATA, {"path": "", "text": params_path.read_text()})
    bar = Progress(progress, plant_cfg.duration)
    started = time.monotonic()
    try:
        error = _loop(writer, plant_cfg, ref_cfg, ctl_cfg, bar, stop, relays)
        code = 130 if error is INTERRUPTED else 1 if error else 0
    finally:
        wall = time.monotonic() - started
        bar.close()
        writer.add_metadata(RUN_METADATA, {"wall_time": repr(wall), "mode": "headless"})
        writer.close()
    return LoopOutcome(code, error)


def _loop(writer, plant_cfg, ref_cfg, ctl_cfg, bar, stop, relays=None) -> str | None:
    """The lockstep order without messaging; the divergence message, if any.

    With relays (issue 11) the controller sees the feedback relay's output
    and the plant steps on the command relay's, as the node graph does."""
    relays = relays or {}
    plant = PlantSimulator(plant_cfg)
    reference = ReferenceTrajectory(ref_cfg)
    law = make_law(ctl_cfg)
    baseline = ctl_cfg.law != "adaptive_nn"
    period = plant_cfg.control_period_ns
    feedback = (TransportDelay(relays["feedback_delay"], period, 6)
                if "feedback_delay" in relays else None)
    command = (TransportDelay(relays["command_delay"], period, 2, initial=(0.0, 0.0))
               if "command_delay" in relays else None)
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
        effort = plant.effort
        write(JOINT_STATES, state_cdr.encode(t_ns, (q1, q2), (v1, v2), effort), t_ns)
        if feedback is not None:
            q1, q2, v1, v2, e1, e2 = (float(x) for x in feedback.sample(
                t_ns, (q1, q2, v1, v2, effort[0], effort[1])))
            write(FEEDBACK_DELAYED, state_cdr.encode(t_ns, (q1, q2), (v1, v2), (e1, e2)), t_ns)
        y_r, y_r_dot, y_r_ddot = samples.pop(k)
        report = k % diag_every == 0
        if baseline:
            u, diagnostics = law.step(t_ns / NS_PER_S, (q1, q2), (v1, v2), y_r, y_r_dot,
                                      report, y_r_ddot)
        else:
            u, diagnostics = law.step(t_ns / NS_PER_S, (q1, q2), (v1, v2), y_r, y_r_dot,
                                      report)
        write(EFFORT_COMMAND, effort_cdr.encode(t_ns, effort=u), t_ns)
        if report:
            write(DIAGNOSTICS, diag_cdr.encode(t_ns, diagnostics), t_ns)
        if command is not None:
            u = tuple(float(x) for x in command.sample(t_ns, u))
            write(COMMAND_DELAYED, effort_cdr.encode(t_ns, effort=u), t_ns)
        try:
            plant.step(*u)
        except DivergenceError as exc:
            return str(exc)
    bar.update(steps * period_ns / NS_PER_S)
    return None
