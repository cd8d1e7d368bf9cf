"""One sweep point: a parameter tree and a duration in, metrics.json's keys out.

``run_point`` is the only function a Dask worker runs, so it never raises:
a point that diverges is ``status: diverged`` (``sim_duration`` the time it
diverged at), any other failure ``status: error``, each with a one-line
``error``.
"""

from __future__ import annotations

import copy
import shutil
import tempfile
import time
from pathlib import Path

#: The metric columns of results.csv, as metrics.json names them.
METRIC_KEYS = ("rms_tracking_error", "max_tracking_error", "max_abs_effort",
               "max_abs_effort_after_1s", "steps", "sim_duration", "wall_time")


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def run_point(tree: dict, duration: float, bag: str | None = None) -> dict:
    """The metrics of one headless run, plus ``status`` and ``error``; with
    ``bag`` (a directory path on the worker) the run is also recorded there."""
    started = time.perf_counter()
    try:
        result = _recorded(tree, duration, Path(bag)) if bag else _evaluate(tree, duration)
    except Exception as exc:          # a worker must hand back a row, whatever failed
        result = {"status": "error", "error": one_line(exc)}
    result["task_seconds"] = time.perf_counter() - started
    return result


def run_batch(jobs) -> list:
    """Several points in one Dask task, ``[(index, tree, duration, bag), ...]``
    in, ``[(index, result), ...]`` out: fewer round trips for short points."""
    return [(index, run_point(tree, duration, bag)) for index, tree, duration, bag in jobs]


def _evaluate(tree: dict, duration: float) -> dict:
    """The compiled headless loop, no bag, no ROS import."""
    from delayed_arm_sim.run.headless import evaluate
    return evaluate(tree, duration)


def _recorded(tree: dict, duration: float, bag: Path) -> dict:
    """The headless loop recorded into the bag directory ``bag`` (replaced if
    there: a resumed sweep reruns a point whose row was lost), metrics from it."""
    from delayed_arm_sim.core.params import SHARED
    from delayed_arm_sim.run.headless import run_headless
    from delayed_arm_sim.run.output import parameter_file_text
    from delayed_arm_sim.report.metrics import compute_metrics
    from delayed_arm_sim.report.recording import load_recording

    tree = copy.deepcopy(tree)
    tree["plant"]["duration"] = float(duration)
    tree["plant"]["lockstep"] = True
    tree[SHARED]["expected_recorders"] = 1
    if bag.exists():
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="delayed_arm_point-") as tmp:
        params = Path(tmp) / "params.yaml"
        params.write_text(parameter_file_text(tree))
        outcome = run_headless(tree, bag, params, False, False)
        shutil.copyfile(params, bag / "params.yaml")
    metrics = compute_metrics(load_recording(bag))
    metrics["status"] = "diverged" if outcome.error else "ok"
    metrics["error"] = outcome.error
    return metrics
