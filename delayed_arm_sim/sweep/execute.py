"""Where and how the points run: one point, and the Dask workers that run them.

``run_point`` is the only function a worker runs (``run_batch``: several in
one task), so it never raises: a point that diverges is ``status: diverged``,
any other failure ``status: error``, each with a one-line ``error``.
``open_client`` starts a loopback ``distributed.LocalCluster`` (a
single-threaded worker process per core, no dashboard, Dask's logging
silenced) or connects to a running scheduler; ``run_points`` submits the
points and hands each result back as it completes.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path

#: Seconds to wait for a scheduler to answer, and for its first worker.
CONNECT_TIMEOUT = 30.0


class ClusterError(RuntimeError):
    """The Dask cluster cannot be reached or used; one line."""


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def run_point(tree: dict, duration: float, bag: str | None = None) -> dict:
    """The metrics of one headless run, plus ``status`` and ``error``; with
    ``bag`` (a directory path on the worker) the run is also recorded there."""
    started = time.perf_counter()
    try:
        if bag:
            result = _recorded(tree, duration, Path(bag))
        else:
            from delayed_arm_sim.run.headless import evaluate    # no bag, no ROS import
            result = evaluate(tree, duration)
    except Exception as exc:          # a worker must hand back a row, whatever failed
        result = {"status": "error", "error": one_line(exc)}
    result["task_seconds"] = time.perf_counter() - started
    return result


def run_batch(jobs) -> list:
    """Several points in one Dask task, ``[(index, tree, duration, bag), ...]``
    in, ``[(index, result), ...]`` out: fewer round trips for short points."""
    return [(index, run_point(tree, duration, bag)) for index, tree, duration, bag in jobs]


def _recorded(tree: dict, duration: float, bag: Path) -> dict:
    """The headless loop recorded into the bag directory ``bag`` (replaced if
    there: a resumed sweep reruns a point whose row was lost), metrics from it."""
    from delayed_arm_sim.core.params import SHARED
    from delayed_arm_sim.report.metrics import compute_metrics
    from delayed_arm_sim.report.recording import load_recording
    from delayed_arm_sim.run.headless import run_headless
    from delayed_arm_sim.run.output import PARAMS_FILE, parameter_file_text

    tree = copy.deepcopy(tree)
    tree["plant"]["duration"] = float(duration)
    tree["plant"]["lockstep"] = True
    tree[SHARED]["expected_recorders"] = 1
    if bag.exists():
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="delayed_arm_point-") as tmp:
        params = Path(tmp) / PARAMS_FILE
        params.write_text(parameter_file_text(tree))
        outcome = run_headless(tree, bag, params, False, False)
        shutil.copyfile(params, bag / PARAMS_FILE)
    metrics = compute_metrics(load_recording(bag))
    metrics["status"] = "diverged" if outcome.error else "ok"
    metrics["error"] = outcome.error
    return metrics


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None):
    """A connected ``distributed.Client``, torn down (with its cluster) on exit."""
    for name in ("distributed", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as exc:   # a ROS workspace without the pip dependencies
        raise ClusterError(f"sweeps need dask and distributed ({exc}): "
                           f"pip install dask distributed") from None

    # worker-saturation inf: the embedded scheduler hands every task to a worker
    # at once (Dask's queuing otherwise waits for a free thread: one scheduler
    # round trip, a few ms, per point, which is 5-10 % of a compiled 10 s point)
    with dask.config.set({"logging.distributed": "critical",
                          "distributed.scheduler.worker-saturation": float("inf")}):
        if scheduler:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"--scheduler {scheduler}: cannot connect "
                                   f"({one_line(exc)})") from None
            with client:
                _check_workers(client, scheduler)
                yield client
            return
        # no dashboard; the scheduler's own HTTP routes (health, metrics) on a
        # free loopback port rather than its default 8787, which parallel
        # sweeps would fight over
        cluster = LocalCluster(n_workers=workers or len(os.sched_getaffinity(0)),
                               threads_per_worker=1,
                               processes=True, host="127.0.0.1", dashboard_address=None,
                               scheduler_kwargs={"dashboard": False,
                                                 "dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.CRITICAL)
        with cluster, Client(cluster) as client:
            yield client


def _check_workers(client, scheduler) -> None:
    """Refuse a cluster without workers, or whose workers lack this package."""
    from importlib.metadata import version
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError):
        raise ClusterError(f"--scheduler {scheduler}: no worker joined within "
                           f"{CONNECT_TIMEOUT:g} s") from None
    try:
        client.run(version, "delayed_arm_sim")
    except Exception as exc:          # raised on a worker, re-raised here
        raise ClusterError(f"--scheduler {scheduler}: a worker cannot use delayed_arm_sim "
                           f"({one_line(exc)}); install the package on every worker") from None


#: Seconds between looks at finished tasks (and at the stop flag).
POLL_S = 0.01


class Interrupted(Exception):
    """The stop flag was set (Ctrl-C, SIGTERM): the sweep stops, rows so far kept."""


def run_points(client, jobs, on_result, progress=None, batch: int = 1, stop=None):
    """Run ``jobs`` (``(index, tree, duration, bag)``) on the cluster, ``batch``
    points per Dask task; call ``on_result(index, result)`` in this process as
    each task completes, in the order they complete.  A true ``stop`` (a flag
    like ``run.loop.StopRequest``) raises ``Interrupted`` between results:
    signals set a flag rather than raise inside Dask's own calls.

    A point whose task fails (its worker died, say) gets ``status: error``
    with the reason; the others go on.  Losing the scheduler ends the sweep
    with ``ClusterError`` (the rows written so far stay).
    """
    from distributed import as_completed
    from distributed.client import FutureCancelledError

    jobs = list(jobs)
    futures = {}
    for start in range(0, len(jobs), batch):
        chunk = jobs[start:start + batch]
        key = f"delayed-arm-point-{chunk[0][0]}-{os.getpid()}-{time.time_ns()}"
        futures[client.submit(run_batch, chunk, pure=False, key=key)] = [j[0] for j in chunk]
    left = len(jobs)
    pending = as_completed(list(futures))
    while not pending.is_empty():
        if stop:
            raise Interrupted
        done = pending.next_batch(block=False)
        if not done:
            time.sleep(POLL_S)
            continue
        for future in done:
            indices = futures.pop(future)
            if future.status == "finished":
                results = future.result()
            elif future.status == "cancelled":
                raise ClusterError("the Dask scheduler cancelled the sweep's tasks "
                                   "(scheduler lost?); rerun with --resume")
            else:
                try:
                    exc = future.exception()
                except FutureCancelledError:
                    raise ClusterError("the Dask scheduler was lost; rerun with --resume") \
                        from None
                failed = {"status": "error", "error": f"worker: {one_line(exc)}"}
                results = [(index, dict(failed)) for index in indices]
            future.release()
            for index, result in results:
                on_result(index, result)
            left -= len(indices)
        if progress is not None:
            progress(running=_running(client, left, batch))


def _running(client, left, batch) -> int:
    """Points running now: tasks the scheduler has handed to workers (some may
    wait there for a thread), at most one per worker thread, × points per task."""
    try:
        threads = sum(client.nthreads().values())
        tasks = min(threads, sum(len(keys) for keys in client.processing().values()))
    except Exception:                 # a progress figure is not worth failing the sweep
        return 0
    return min(left, tasks * batch)
