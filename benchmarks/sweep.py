"""The sweep's speed: throughput with 1 and 2 workers, and the overhead per point.

``sweep_bench`` runs the paper scenario as identical points on an embedded
``LocalCluster`` (the one ``delayed-arm sweep`` starts), once per worker
count, after one short warm-up point per worker (imports, compilation),
``batch`` points per Dask task (``delayed-arm sweep --batch``):

- ``throughput``: simulated seconds per wall second, points × duration over
  the wall time from the first submission to the last result;
- ``speedup``: throughput with the most workers over that with one;
- ``overhead_per_point_s``: worker-seconds of the sweep not spent inside
  ``run_point`` (scheduling, transfer, result collection, idle workers at
  the end), per point: (wall × workers − Σ run_point time) / points;
- ``overhead_of_10s_point``: that overhead over the cost of a 10 s point
  (one point's median ``run_point`` time scaled to 10 simulated s).
"""

from __future__ import annotations

import statistics
import time

from delayed_arm_sim.core.params import parameter_tree

WARMUP_DURATION = 0.01


def _timed(client, tree, duration, count, batch=1):
    """Wall time of ``count`` points, and their results."""
    from delayed_arm_sim.sweep.execute import run_points
    results = []
    started = time.perf_counter()
    run_points(client, [(i, tree, duration, None) for i in range(count)],
               lambda index, result: results.append(result), batch=batch)
    return time.perf_counter() - started, results


def sweep_bench(duration: float = 10.0, points_per_worker: int = 16,
                workers=(1, 2), batch: int = 1, repeat: int = 3) -> dict:
    """The figures above, one entry per worker count (``by_workers``), each from
    the median-wall one of ``repeat`` sweeps on the same cluster (one sweep of
    a compiled loop lasts about a second, short enough for a neighbour's burst
    of work to swing it)."""
    from delayed_arm_sim.sweep.execute import open_client
    tree = parameter_tree()
    by_workers = {}
    for n in workers:
        with open_client(workers=n) as client:
            client.wait_for_workers(n)
            _timed(client, tree, WARMUP_DURATION, n)
            count = n * points_per_worker
            runs = sorted((_timed(client, tree, duration, count, batch)
                           for _ in range(max(1, repeat))), key=lambda run: run[0])
            wall, results = runs[len(runs) // 2]
        bad = [r for r in results if r.get("status") != "ok"]
        if bad:
            raise RuntimeError(f"sweep bench: a point failed: {bad[0].get('error')}")
        inside = [r["task_seconds"] for r in results]
        overhead = (wall * n - sum(inside)) / count
        point_10s = statistics.median(inside) * 10.0 / duration
        by_workers[str(n)] = {
            "points": count,
            "wall_s": wall,
            "throughput": count * duration / wall,
            "point_s": statistics.median(inside),
            "overhead_per_point_s": overhead,
            "overhead_of_10s_point": overhead / point_10s,
        }
    result = {"duration_s": duration, "points_per_worker": points_per_worker, "batch": batch,
              "repeat": repeat,
              "by_workers": by_workers}
    one, most = str(min(workers)), str(max(workers))
    if one != most:
        result["speedup"] = by_workers[most]["throughput"] / by_workers[one]["throughput"]
    result["overhead_of_10s_point"] = by_workers[one]["overhead_of_10s_point"]
    return result


#: 20 points of 2 s: the paper's scenario over five gains k3 and four control periods.
FIRST_SWEEP_SPEC = """\
base: {base}
duration: 2.0
grid:
  controller.k3: [[10.0, 10.0], [20.0, 20.0], [37.0, 37.0], [50.0, 50.0], [60.0, 60.0]]
  /**.control_period: [0.0002, 0.00025, 0.0003, 0.0004]
"""


def first_sweep(repeat: int = 2) -> dict:
    """Wall s of ``delayed-arm sweep`` (20 points of 2 s): into an empty numba
    cache (``NUMBA_CACHE_DIR`` a fresh directory: the parent compiles the cores
    while the workers start), after the install's compile step in such a
    cache (``make install`` runs ``compile_cores``), and warm (medians of
    ``repeat``); each over warm, in wall and in CPU s of the sweep and its
    workers (wall swings with a loaded machine's neighbours)."""
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    base = Path(__file__).resolve().parents[1] / "config" / "paper.yaml"
    figures = {"cold": [], "after_install": [], "warm": [], "install_compile": []}
    cpus = {name: [] for name in figures}
    with tempfile.TemporaryDirectory(prefix="bench-first-sweep-") as tmp:
        spec = Path(tmp) / "first.yaml"
        spec.write_text(FIRST_SWEEP_SPEC.format(base=base))

        def timed(argv, env, name):
            started, cpu = time.perf_counter(), _children_cpu()
            subprocess.run(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, check=True, timeout=900, cwd=tmp)
            cpus[name].append(_children_cpu() - cpu)
            return time.perf_counter() - started

        sweep = [sys.executable, "-P", "-m", "delayed_arm_sim.cli", "sweep", str(spec),
                 "--out", str(Path(tmp) / "out"), "--force", "--no-progress"]
        compile_step = [sys.executable, "-P", "-c", "from delayed_arm_sim.run.headless "
                        "import compile_cores; compile_cores()"]
        for i in range(repeat):
            cold = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp)}
            figures["cold"].append(timed(sweep, cold, "cold"))
            figures["warm"].append(timed(sweep, cold, "warm"))
            installed = {**os.environ, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp)}
            figures["install_compile"].append(timed(compile_step, installed, "install_compile"))
            figures["after_install"].append(timed(sweep, installed, "after_install"))
    result = {key: statistics.median(values) for key, values in figures.items()}
    result["cold_over_warm"] = result["cold"] / result["warm"]
    result["after_install_over_warm"] = result["after_install"] / result["warm"]
    result["target_after_install_over_warm"] = 1.5
    result["cpu_s"] = {name: statistics.median(values) for name, values in cpus.items()}
    result["after_install_over_warm_cpu"] = (result["cpu_s"]["after_install"]
                                             / result["cpu_s"]["warm"])
    result["runs"] = figures
    return result


def _children_cpu() -> float:
    """CPU s of every waited-for descendant so far (the sweep and its workers)."""
    import resource
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime
