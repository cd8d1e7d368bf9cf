"""``delayed-arm run --headless``: the compiled closed loop, no ROS messaging.

``core.closed_loop.simulate`` runs the loop in the order lockstep imposes
(sample t_k, reference at t_k, u_k, integrate) with the same compiled steps
the nodes call, and hands back arrays.  From them this module writes

- with a bag (``run --headless``): the same messages the nodes publish, into
  the same kind of bag, so ``report BAG`` treats both alike and the metrics
  agree exactly; the bag is not read back: its completeness is checked from
  the stamps it was written from, and the report of a finished run comes from
  the arrays, as without a bag;
- ``metrics.json`` (and the figures) straight from the arrays, computed by
  ``metrics.compute_metrics`` on a ``series.Recording`` built from them, the
  very definitions ``report`` uses (``--no-bag``: only these).

``evaluate(tree, duration)`` is the same run for a sweep: the metrics as a
dict, plus ``status`` and ``error``.  Nothing here imports rclpy.  The wall
time is the loop's: the kernel is compiled (or loaded from its cache) by a
one-step run before the clock starts (``bench`` measures that start-up as
``start_s``).
"""

from __future__ import annotations

import copy
import os
import time
from pathlib import Path

import numpy as np

from delayed_arm_sim.run.closed_loop import SimulationResult, simulate
from delayed_arm_sim.core.params import (
    ParameterError,
    experiment_configs,
    parameter_tree,
    transport_delay_configs,
)
from delayed_arm_sim.core.timebase import ns_to_seconds
from delayed_arm_sim.run.loop import INTERRUPTED, LoopOutcome, RunError
from delayed_arm_sim.run.progress import Progress
from delayed_arm_sim.interface.topics import (
    CLOCK,
    COMMAND_DELAYED,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    FEEDBACK_DELAYED,
    JOINT_STATES,
    REFERENCE,
)


def _timed_simulation(tree, plant_cfg, ref_cfg, ctl_cfg, progress=None, stop=None):
    """The compiled loop of the tree's configs and its relays, and its wall
    seconds (a one-step call first compiles or loads it, untimed)."""
    relays = transport_delay_configs(tree)
    simulate(plant_cfg, ref_cfg, ctl_cfg, steps=1, relays=relays)
    started = time.monotonic()
    result = simulate(plant_cfg, ref_cfg, ctl_cfg, progress=progress, stop=stop, relays=relays)
    return result, time.monotonic() - started


def run_headless(tree, out, params_path, progress, stop, *, bag: bool = True,
                 report: bool = True) -> LoopOutcome:
    """The run; with ``bag`` false, metrics.json (and the figures if ``report``)
    in ``out`` (the outcome carries the metrics)."""
    plant_cfg, ref_cfg, ctl_cfg = experiment_configs(tree)
    bar = Progress(progress, plant_cfg.duration)
    try:
        result, wall = _timed_simulation(tree, plant_cfg, ref_cfg, ctl_cfg,
                                         progress=bar.update, stop=lambda: bool(stop))
    finally:
        bar.close()
    error = INTERRUPTED if result.interrupted else result.error
    code = 130 if result.interrupted else 1 if result.error else 0
    recorded = None
    if bag:
        from delayed_arm_sim.bag import BagWriteError
        from delayed_arm_sim.bag.headless_bag import write_headless_bag
        try:
            _, wall = write_headless_bag(out, result, plant_cfg, ref_cfg, ctl_cfg,
                                         Path(params_path).read_text(), wall)
        except BagWriteError as exc:
            raise RunError(str(exc)) from None
        recorded = written_stamps(result, plant_cfg)
        if code != 0 or not report:     # `report` of the bag, as for the other modes
            return LoopOutcome(code, error, result.steps, recorded=recorded)
    from delayed_arm_sim.report.metrics import compute_metrics, write_metrics
    from delayed_arm_sim.run.output import METRICS_FILE
    recording = recording_from_result(result, plant_cfg, ref_cfg, wall)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        metrics = compute_metrics(recording)
        write_metrics(out / METRICS_FILE, metrics)
        if report:
            from delayed_arm_sim.report.figures import write_figures
            write_figures(recording, out)
    except OSError as exc:
        raise RunError(f"cannot write into {exc.filename or out}: "
                       f"{exc.strerror or type(exc).__name__}") from None
    return LoopOutcome(code, error, result.steps, metrics, recorded)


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
                             f"({ns_to_seconds(plant_cfg.control_period_ns):g} s), got {duration!r}")
    result, wall = _timed_simulation(tree, plant_cfg, ref_cfg, ctl_cfg)
    from delayed_arm_sim.report.metrics import compute_metrics
    metrics = compute_metrics(recording_from_result(result, plant_cfg, ref_cfg, wall))
    metrics["status"] = "diverged" if result.error else "ok"
    metrics["error"] = result.error
    return metrics


#: Left in the numba cache once the closed loop has been compiled into it.
COMPILED_MARK = "closed-loop-compiled"


def compile_cores(tree: dict | None = None, say=None) -> None:
    """Compile the closed loop of ``tree`` (default: the defaults) and the bag's
    gather into the shared numba cache, or load them from there; ``say(text)``
    is told when that cache was empty.  ``make install`` does it once per
    install, and a sweep before its workers need it (else each compiles it)."""
    mark = Path(os.environ.get("NUMBA_CACHE_DIR") or ".") / COMPILED_MARK
    if say is not None and not mark.exists():
        say("compiling the cores (once per install)")
    tree = parameter_tree() if tree is None else tree
    evaluate(tree, ns_to_seconds(experiment_configs(tree)[0].control_period_ns))
    from delayed_arm_sim.bag.gather import gather          # the headless bag's
    gather(np.zeros(32, np.uint8), np.zeros(1, np.int64), np.zeros((1, 1), np.uint8), 0,
           np.zeros(1, np.int64))
    mark.parent.mkdir(parents=True, exist_ok=True)
    mark.touch()


# ---------------------------------------------------------------- the arrays as a recording


def topic_counts(result: SimulationResult, plant_cfg, ref_cfg) -> dict:
    """The messages a bag of this run holds per topic (what ``write_headless_bag``
    writes, and the nodes publish)."""
    from delayed_arm_sim.bag.headless_bag import reference_chunks
    n = result.steps
    clock_every = plant_cfg.clock_every
    chunks, _ = reference_chunks(n, result.control_period_ns, clock_every,
                                 ref_cfg.preview_points, ref_cfg.lookahead_ns)
    counts = {CLOCK: (n + clock_every - 1) // clock_every, JOINT_STATES: n,
              REFERENCE: len(chunks), EFFORT_COMMAND: n,
              DIAGNOSTICS: len(result.diagnostics_t_ns)}
    if result.feedback is not None:
        counts[FEEDBACK_DELAYED] = n
    if result.command is not None:
        counts[COMMAND_DELAYED] = n
    return counts


def written_stamps(result: SimulationResult, plant_cfg) -> dict:
    """{topic: log times} of the lockstep topics in the bag written from ``result``
    (what ``completeness.gaps`` checks, without reading the bag back)."""
    t_ns = np.asarray(result.t_ns, dtype=np.int64)
    return {JOINT_STATES: t_ns, EFFORT_COMMAND: t_ns, CLOCK: t_ns[::plant_cfg.clock_every],
            DIAGNOSTICS: np.asarray(result.diagnostics_t_ns, dtype=np.int64)}


def recording_from_result(result: SimulationResult, plant_cfg, ref_cfg,
                          wall_time: float | None):
    """A ``series.Recording`` of the arrays, as ``report`` would read it from the
    bag (the reference as its samples on the control grid)."""
    from delayed_arm_sim.report.recording import Recording
    t_ns = result.t_ns
    t = ns_to_seconds(t_ns)
    return Recording(
        t_ns=t_ns, t=t, q=result.q, qdot=result.qdot, effort_held=result.effort_held,
        t_u_ns=t_ns, t_u=t, u=result.u,
        t_ref_ns=t_ns, t_ref=t, ref_pos=result.y_r, ref_vel=result.y_r_dot,
        ref_acc=result.y_r_ddot, y_r=result.y_r, y_r_dot=result.y_r_dot,
        y_r_ddot=result.y_r_ddot,
        t_diag_ns=result.diagnostics_t_ns, t_diag=ns_to_seconds(result.diagnostics_t_ns),
        diagnostics={label: result.diagnostics[:, i]
                     for i, label in enumerate(result.diagnostic_labels)},
        wall_time=wall_time, topic_counts=topic_counts(result, plant_cfg, ref_cfg))


