"""``delayed-arm run``: the lockstep experiment, recorded, reported.

The same nodes and cores driven three ways: in one process on one executor
over real DDS (default), each node its own OS process as ``ros2 run`` starts
them (``--processes``), or the cores in one Python loop with no messaging
(``--headless``).  Each run claims a ROS domain id of its own; the output
directory is the rosbag2 bag with params.yaml, metrics and figures beside it,
made by ``report`` from the bag alone.
"""

from __future__ import annotations

import contextlib
import secrets
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from delayed_arm_sim.core.params import SHARED, ParameterError, experiment_configs
from delayed_arm_sim.core.params import load_parameter_file, parameter_tree
from delayed_arm_sim.core.params import transport_delay_configs
from delayed_arm_sim.ros.isolation import claim_domain_id, ros_environment
from delayed_arm_sim.run.loop import INTERRUPTED_NO_BAG, LoopOutcome, RunError, StopRequest
from delayed_arm_sim.run.output import METRICS_FILE, PARAMS_FILE, OutputError, has_bag
from delayed_arm_sim.run.output import install_file
from delayed_arm_sim.run.output import parameter_file_text, prepare_output
from delayed_arm_sim.viewer import ViewerError


@dataclass
class RunOptions:
    config: Path | None = None
    duration: float | None = None      # None: the config's plant.duration, else 20 s
    out: Path = Path("runs/latest")
    processes: bool = False
    headless: bool = False
    no_bag: bool = False               # --headless only: metrics.json (and figures), no bag
    force: bool = False
    open_network: bool = False
    progress: bool | None = None       # None: when stderr is a terminal
    report: bool = True
    foxglove_port: int | None = None   # --foxglove: serve live on this port
    rate: float | None = None          # --foxglove's pace (None: 1, real time)
    wait_for_subscribers: int = 0      # --foxglove: start once this many clients subscribed
    serve_after: bool = True           # --foxglove: serve on after the end, until Ctrl-C
    viewer_topics: bool = False        # --viewer-topics: viewer.mcap beside the bag

    @property
    def pace(self) -> float:
        return 1.0 if self.rate is None else self.rate


#: ROS stamps hold int32 seconds: no run may reach past them.
MAX_DURATION_S = 2**31 - 1

#: The length of a run when neither --duration nor the config's plant.duration gives one.
DEFAULT_DURATION_S = 20.0


def experiment_tree(options: RunOptions) -> dict:
    """The parameter tree of a run: the file's values over the paper's, plus the run's.

    What the run sets itself: the duration (``--duration``, else the config's
    ``plant.duration``, else 20 s), lockstep (a config that turns it off is
    refused), ``expected_recorders`` (its recorder; a config's other value
    is not used, and a note says so) and ``run_id`` (a fresh one: 64 random
    bits after a letter prefix, so that no parameter file parser takes it for
    a number; a config's, such as an earlier run's, is replaced silently), so
    a run's own ``params.yaml`` runs again.
    """
    tree = load_parameter_file(options.config) if options.config else parameter_tree()
    experiment_configs(tree)                     # every value as given, also those the run sets
    duration = options.duration
    if duration is None:
        duration = tree["plant"]["duration"] or DEFAULT_DURATION_S
    if not 0 < duration <= MAX_DURATION_S:
        raise ParameterError(f"--duration: must be positive and at most {MAX_DURATION_S} s "
                             f"(a ROS stamp's seconds), got {duration:g}")
    if tree["plant"]["lockstep"] is not True:
        raise ParameterError(f"{options.config}: plant.lockstep: delayed-arm run is always "
                             f"lockstep; remove it or set it true")
    run_id = f"run-{secrets.token_hex(8)}"
    for section, params in tree.items():
        given = params.get("expected_recorders")
        if given not in (None, 0, 1):
            print(f"delayed-arm run: note: {options.config}: {section}.expected_recorders: "
                  f"the run sets it (1, its recorder); {given} is not used", file=sys.stderr)
        if given is not None:
            params["expected_recorders"] = 1
        if section == SHARED or "run_id" in params:
            params["run_id"] = run_id
    tree["plant"]["duration"] = float(duration)
    plant = experiment_configs(tree)[0]          # every value checked before anything starts
    transport_delay_configs(tree)                # and the relays'
    period_ns = plant.control_period_ns
    if duration * 1e9 < period_ns:
        raise ParameterError(f"--duration: must be at least one control period "
                             f"({period_ns / 1e9:g} s), got {duration}")
    duration_ns = round(duration * 1e9)
    if duration_ns % period_ns:
        below = duration_ns // period_ns * period_ns
        raise ParameterError(f"--duration: {duration:g} s is not a whole number of "
                             f"control periods ({period_ns / 1e9:g} s); use "
                             f"{below / 1e9:g} or {(below + period_ns) / 1e9:g}")
    return tree


def run(options: RunOptions) -> int:
    """Carry out a run; returns the exit status (0 success)."""
    with StopRequest() as stop:              # from the start: no Ctrl-C traceback
        try:
            tree = experiment_tree(options)
            if options.no_bag and not options.headless:
                raise ParameterError("--no-bag: only with --headless")
            if options.no_bag and options.viewer_topics:
                raise ParameterError("--viewer-topics: needs the bag; not with --no-bag")
            for flag, given in (("--rate", options.rate is not None),
                                ("--wait-for-subscribers", options.wait_for_subscribers)):
                if given and options.foxglove_port is None:
                    raise ParameterError(f"{flag}: only with --foxglove")
            # a port in use ends the command before anything is written
            view = _open_view(options, tree)
        except (ParameterError, ViewerError) as exc:
            return _fail(str(exc), 2)
        with view or contextlib.nullcontext():
            if view and not view.wait_for_clients(options.wait_for_subscribers, lambda: stop):
                return _fail(INTERRUPTED_NO_BAG, 130)
            try:
                plan = prepare_output(options.out, options.force)
            except OutputError as exc:
                return _fail(str(exc), 2)
            if stop:
                plan.abort()
                return _fail(INTERRUPTED_NO_BAG, 130)
            code = _run(options, tree, plan, view, stop)
            if view and options.serve_after and not stop:
                view.serve_until(lambda: stop)       # Ctrl-C: the run's own status
            return code


def _fail(error: str, code: int) -> int:
    print(f"delayed-arm run: {error}", file=sys.stderr)
    return code


def _open_view(options: RunOptions, tree):
    """The live Foxglove server of ``--foxglove`` (None without it)."""
    if options.foxglove_port is None:
        return None
    try:
        from delayed_arm_sim.viewer.live import open_run_view
    except ImportError as exc:                   # a ROS workspace without the pip package
        raise ViewerError(f"--foxglove: needs foxglove-sdk ({exc}): "
                          f"pip install foxglove-sdk") from None
    if options.processes and options.pace:
        print("delayed-arm run: note: --processes runs are not paced: each node is a process "
              "of its own and runs as fast as it can", file=sys.stderr)
    in_process = not (options.processes or options.headless)
    return open_run_view(options.foxglove_port, tree, options.processes,
                         rate=options.pace if in_process else 0.0)


def _add_viewer_topics(bag_dir: Path) -> None:
    """``--viewer-topics``: viewer.mcap beside the bag; a failure is one line on
    stderr (the bag itself is untouched)."""
    from delayed_arm_sim.viewer.bags import add_viewer_topics
    try:
        add_viewer_topics(bag_dir)
    except (OSError, ValueError) as exc:          # BagError is a ValueError
        print(f"delayed-arm run: --viewer-topics: {exc}", file=sys.stderr)


def _run(options: RunOptions, tree, plan, view, stop) -> int:
    """The loop into ``plan.write_dir``; params.yaml beside the bag, then the
    run put in place if it succeeded (else an old run stays, see ``_keep_old``),
    then the report."""
    progress = sys.stderr.isatty() if options.progress is None else options.progress
    bag_dir = plan.write_dir
    with tempfile.TemporaryDirectory(prefix="delayed_arm_run-") as tmp:
        params_path = Path(tmp) / PARAMS_FILE
        params_path.write_text(parameter_file_text(tree))
        try:
            outcome = _drive(options, tree, params_path, progress, bag_dir, stop, view)
            if options.viewer_topics and (bag_dir / "metadata.yaml").exists():
                _add_viewer_topics(bag_dir)
        except (RunError, OSError) as exc:        # OSError: the bag's own (BagWriteError)
            _fail(str(exc), 1)
            _keep_old(options, plan)
            return 1
        except BaseException:
            if not has_bag(bag_dir):
                plan.abort()
            raise
        if outcome.metrics is None and not has_bag(bag_dir):   # --no-bag: metrics.json only
            plan.abort()                         # nothing new: the old run stays
            error = INTERRUPTED_NO_BAG if outcome.exit_code == 130 else outcome.error
            return _fail(error or "no bag was written", outcome.exit_code or 1)
        errors = [outcome.error]
        if (bag_dir / "metadata.yaml").exists():
            errors.append(_check_complete(bag_dir, tree, outcome))
        try:
            install_file(params_path, bag_dir / PARAMS_FILE)
        except OutputError as exc:
            errors.append(str(exc))
        errors = [error for error in errors if error]
        if not (outcome.exit_code or errors):
            try:
                plan.commit()
            except OutputError as exc:
                errors.append(str(exc))
    code = outcome.exit_code or (1 if errors else 0)
    for error in errors:
        print(f"delayed-arm run: {error}", file=sys.stderr)
    _keep_old(options, plan)
    metrics = outcome.metrics
    if metrics is None:
        if not options.report or code == 130 or not (plan.write_dir / "metadata.yaml").exists():
            return code
        from delayed_arm_sim.report.report import report
        try:
            metrics = report(plan.write_dir, allow_incomplete=True)   # its gap said above
        except (ValueError, OSError) as exc:
            return _fail(f"report: {exc}", code or 1)
    if stop and not code:                        # a signal in the report phase: the run is whole
        return _fail(f"interrupted; the run is in {plan.write_dir}, its report may be "
                     f"incomplete (delayed-arm report makes it again)", 128 + stop.signum)
    print(summary_table(metrics, plan.write_dir))
    return code


def _keep_old(options: RunOptions, plan) -> None:
    """A ``--force`` run that failed (an error, a divergence, a gap, a signal,
    a full disk) replaces nothing: the old run stays, and the new one, if it
    recorded anything (a bag, or --no-bag's metrics), stays beside it, named in
    one line."""
    if not plan.replacing:
        return
    if has_bag(plan.write_dir) or (plan.write_dir / METRICS_FILE).exists():
        print(f"delayed-arm run: {options.out}: the old run is kept; this run is in "
              f"{plan.write_dir}", file=sys.stderr)
    else:
        plan.abort()


def _check_complete(bag_dir: Path, tree: dict, outcome: LoopOutcome) -> str | None:
    """The recording against the loop's own counts; one line naming any gap."""
    from delayed_arm_sim.report.completeness import gaps
    planned = experiment_configs(tree)[0].steps
    steps = outcome.steps
    if steps is None:
        if outcome.exit_code != 0:
            return None                          # how far the loop got is not known
        steps = planned
    try:
        return gaps(bag_dir, tree, steps, finished=steps >= planned,
                    recorded=outcome.recorded)
    except Exception as exc:                     # a bag that cannot be read back
        return f"cannot check the recording in {bag_dir}: {exc}"


def _drive(options, tree, params_path, progress, bag_dir, stop, view=None) -> LoopOutcome:
    if options.headless:
        from delayed_arm_sim.run.headless import run_headless
        outcome = run_headless(tree, bag_dir, params_path, progress, stop,
                               bag=not options.no_bag, report=options.report)
        if view is not None and not options.no_bag:     # --foxglove: the bag at real time
            from delayed_arm_sim.viewer.bags import serve_recorded
            serve_recorded(view, bag_dir, stop, options.pace)
        return outcome
    try:
        claim = claim_domain_id()
    except (OSError, RuntimeError) as exc:
        raise RunError(f"cannot claim a ROS domain id: {exc}") from None
    with claim:
        env = ros_environment(claim.domain_id, options.open_network)
        if options.processes:
            from delayed_arm_sim.run.processes import run_processes
            return run_processes(tree, bag_dir, params_path, env, progress, stop,
                                 view=view, keep_fds=(claim.fileno(),))
        from delayed_arm_sim.run.in_process import run_in_process
        return run_in_process(tree, bag_dir, params_path, env, progress, stop, view=view,
                              shown_as=str(options.out))


#: The summary a run prints: (label, metrics.json key, unit).
SUMMARY = (
    ("steps", "steps", ""),
    ("simulated time", "sim_duration", "s"),
    ("wall time", "wall_time", "s"),
    ("real-time factor", "real_time_factor", ""),
    ("rms tracking error (2nd half)", "rms_tracking_error", "rad"),
    ("max tracking error (2nd half)", "max_tracking_error", "rad"),
    ("max |u|", "max_abs_effort", "N m"),
    ("max |u| after 1 s", "max_abs_effort_after_1s", "N m"),
)


def summary_table(metrics: dict, out: Path) -> str:
    width = max(len(label) for label, _, _ in SUMMARY)
    lines = [f"run in {out}"]
    for label, key, unit in SUMMARY:
        value = metrics.get(key)
        text = f"{value:.4g}" if isinstance(value, float) else "-" if value is None else value
        lines.append(f"  {label:<{width}}  {text} {unit}".rstrip())
    return "\n".join(lines)
