"""``delayed-arm sweep`` end to end, on real Dask clusters.

The installed command as a user runs it: an embedded ``LocalCluster`` with
two worker processes, a sweep killed and resumed, and a cluster of its own
(``dask scheduler`` and two ``dask worker`` processes on localhost).  The
expected values: the steps of each point by hand (duration / T_s), the
metrics.json that ``delayed-arm run --headless`` writes for the same
parameters, and docs/MODEL.md's divergence at T_s = 0.5 ms within ~10 ms.
"""

from __future__ import annotations

import csv
import json
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from delayed_arm_sim.run.output import parameter_file_text
from delayed_arm_sim.sweep.execute import run_point
from delayed_arm_sim.sweep.results import row_for
from delayed_arm_sim.sweep.spec import load_spec
from experiment_helpers import (REPO, cli_env, descendants, kill_all, one_line, run_cli,
                                start_cli)

pytestmark = pytest.mark.processes

DASK = REPO / ".venv" / "bin" / "dask"
DURATION = 0.1
PERIODS = [0.0001, 0.0002, 0.0004, 0.0005]          # the last diverges (docs/MODEL.md)
METRICS = ["rms_tracking_error", "max_tracking_error", "max_abs_effort",
           "max_abs_effort_after_1s", "steps", "sim_duration", "wall_time"]


def write_spec(path: Path, doc: dict) -> Path:
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def read_table(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def without_wall_time(rows):
    return [{k: v for k, v in row.items() if k != "wall_time"} for row in rows]


@pytest.fixture(scope="module")
def four_points(tmp_path_factory):
    """A 4-point sweep (T_s swept) on a LocalCluster of two workers."""
    tmp = tmp_path_factory.mktemp("sweep4")
    spec = write_spec(tmp / "periods.yaml", {
        "base": str(REPO / "config" / "paper.yaml"), "duration": DURATION,
        "grid": {"/**.control_period": PERIODS}})
    out = tmp / "out"
    done = run_cli("sweep", spec, "--out", out, "--workers", 2, timeout=300)
    return spec, out, done


def test_sweep_rows_in_spec_order_with_the_columns_of_the_contract(four_points):
    spec, out, done = four_points
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    with open(out / "results.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header == ["point", "/**.control_period", "status", "error", *METRICS]
    rows = read_table(out)
    assert [r["point"] for r in rows] == ["0", "1", "2", "3"]
    assert [json.loads(r["/**.control_period"]) for r in rows] == PERIODS
    for row, period in zip(rows[:3], PERIODS):
        assert row["status"] == "ok" and row["error"] == ""
        assert int(row["steps"]) == round(DURATION / period)            # by hand
        assert float(row["sim_duration"]) == pytest.approx(DURATION)
        assert float(row["rms_tracking_error"]) < 1.0
        assert float(row["wall_time"]) > 0
    # T_s = 0.5 ms diverges within ~10 ms; sim_duration keeps the time it did
    bad = rows[3]
    assert bad["status"] == "diverged"
    assert "diverged" in bad["error"] and "\n" not in bad["error"]
    assert 0 < float(bad["sim_duration"]) < 0.02
    assert int(bad["steps"]) == round(float(bad["sim_duration"]) / 0.0005)
    assert (out / "sweep_line.png").stat().st_size > 0
    as_run = yaml.safe_load((out / "spec.yaml").read_text())
    assert as_run["grid"] == {"/**.control_period": PERIODS}
    assert as_run["duration"] == DURATION
    assert "4 points (3 ok, 1 diverged, 0 error)" in done.stdout


def test_a_row_equals_the_metrics_json_of_run_headless(four_points, tmp_path):
    spec, out, _ = four_points
    point = load_spec(spec).points()[1]                    # the paper's T_s = 0.2 ms
    params = tmp_path / "point1.yaml"
    params.write_text(parameter_file_text(point.tree))
    run_out = tmp_path / "run"
    # with a bag: metrics.json comes from `report` decoding it, not from the
    # arrays the sweep's evaluate computes its row from
    done = run_cli("run", "--headless", "--config", params, "--duration", DURATION,
                   "--out", run_out, "--no-progress")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((run_out / "metrics.json").read_text())
    row = read_table(out)[1]
    assert row["status"] == "ok"
    assert int(row["steps"]) == metrics["steps"]
    for key in ("rms_tracking_error", "max_tracking_error", "max_abs_effort",
                "sim_duration"):
        assert float(row[key]) == pytest.approx(metrics[key], rel=1e-12), key
    assert row["max_abs_effort_after_1s"] == "" and metrics["max_abs_effort_after_1s"] is None


def test_rows_through_dask_equal_the_points_run_here(four_points):
    """A determinism check: the worker processes compute what this process does."""
    spec, out, _ = four_points
    sweep = load_spec(spec)
    here = [row_for(p, sweep.keys, run_point(p.tree, sweep.duration)) for p in sweep.points()]
    assert without_wall_time(read_table(out)) == without_wall_time(here)


def test_same_table_whatever_the_number_of_workers(four_points, tmp_path):
    """One worker, three points per Dask task: the table of two workers, one each."""
    spec, out, _ = four_points
    done = run_cli("sweep", spec, "--out", tmp_path / "one", "--workers", 1, "--batch", 3,
                   timeout=300)
    assert done.returncode == 0, done.stderr
    assert without_wall_time(read_table(tmp_path / "one")) == \
        without_wall_time(read_table(out))


def test_resume_runs_only_the_missing_rows(four_points, tmp_path):
    """A results.csv with rows 0 and 2 (their metrics marked) and row 3 cut short."""
    spec, out, _ = four_points
    rows = read_table(out)
    again = tmp_path / "again"
    again.mkdir()
    for name in ("spec.yaml", "base.yaml"):
        (again / name).write_text((out / name).read_text())
    marked = [dict(rows[0], rms_tracking_error="123.0"), dict(rows[2], rms_tracking_error="456.0")]
    with open(again / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(marked)
    with open(again / "results.csv", "a") as f:
        f.write("3,0.0005,diverged,plant div")                 # killed mid-row
    refused = run_cli("sweep", spec, "--out", again)
    assert refused.returncode == 2 and "--resume" in refused.stderr
    done = run_cli("sweep", spec, "--out", again, "--resume", "--workers", 2, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "2 of 4 points already" in done.stderr and "2 to run" in done.stderr
    resumed = read_table(again)
    assert [r["point"] for r in resumed] == ["0", "1", "2", "3"]
    assert resumed[0]["rms_tracking_error"] == "123.0"       # kept, not recomputed
    assert resumed[2]["rms_tracking_error"] == "456.0"
    assert without_wall_time([resumed[1], resumed[3]]) == without_wall_time([rows[1], rows[3]])


def test_a_killed_sweep_resumes_where_it_stopped(tmp_path):
    spec = write_spec(tmp_path / "k3.yaml", {
        # 40 points of 200,000 steps, ~0.2 s each: the SIGTERM lands with most of
        # them still to run even on a loaded machine (10 s points took ~50 ms)
        "duration": 40.0,
        "grid": {"controller.k3": [[float(k), float(k)] for k in range(20, 60)]}})
    out = tmp_path / "out"
    proc = start_cli("sweep", spec, "--out", out, "--workers", 1)
    children = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            children = descendants(proc.pid)
            text = (out / "results.csv").read_text() if (out / "results.csv").exists() else ""
            if len(text.splitlines()) >= 3:                 # header and two rows
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 130, stderr
        assert "--resume" in stderr and "Traceback" not in stderr
        deadline = time.monotonic() + 30
        while any(c.alive() for c in children) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert children and not [c for c in children if c.alive()]
    finally:
        kill_all(proc, children)
    kept = read_table(out)
    assert 2 <= len(kept) < 40
    done = run_cli("sweep", spec, "--out", out, "--resume", "--workers", 2, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{len(kept)} of 40 points already" in done.stderr
    assert f"{40 - len(kept)} to run" in done.stderr
    rows = read_table(out)
    assert [r["point"] for r in rows] == [str(i) for i in range(40)]
    assert all(r["status"] == "ok" and int(r["steps"]) == 200_000 for r in rows)
    by_point = {r["point"]: r for r in rows}
    for row in kept:                      # the same rows, wall time included: not rerun
        assert by_point[row["point"]] == row


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


def _points_run_by(address) -> dict:
    """How many of the sweep's tasks that scheduler saw completed."""
    from distributed import Client

    def finished(dask_scheduler):      # nested: sent by value, the scheduler has no tests
        return sorted({str(t.key) for t in dask_scheduler.transition_log
                       if str(t.key).startswith("delayed-arm-point-")
                       and t.finish == "memory"})

    with Client(address, timeout=30) as client:
        return {"memory": len(client.run_on_scheduler(finished))}


def test_sweep_on_a_running_scheduler_with_two_workers(four_points, tmp_path):
    spec, out, _ = four_points
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = cli_env()
    logs = [open(tmp_path / f"{name}.log", "w") for name in ("scheduler", "w1", "w2")]
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], env=env, cwd=tmp_path, stdin=subprocess.DEVNULL,
            stdout=logs[0], stderr=subprocess.STDOUT))
        for log in logs[1:]:
            procs.append(subprocess.Popen(
                [str(DASK), "worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard"], env=env, cwd=tmp_path, stdin=subprocess.DEVNULL,
                stdout=log, stderr=subprocess.STDOUT))
        done = run_cli("sweep", spec, "--out", tmp_path / "remote", "--scheduler", address,
                       timeout=300)
        assert done.returncode == 0, done.stderr + (tmp_path / "scheduler.log").read_text()
        assert without_wall_time(read_table(tmp_path / "remote")) == \
            without_wall_time(read_table(out))
        assert all(p.poll() is None for p in procs)        # the cluster outlives the sweep
        assert _points_run_by(address) == {"memory": 4}
    finally:
        _stop(procs[1:])
        _stop(procs[:1])
        for log in logs:
            log.close()


def test_no_scheduler_there_is_one_line(tmp_path, capsys):
    spec = write_spec(tmp_path / "s.yaml", {"duration": 0.01,
                                            "grid": {"controller.k3": [[20.0, 20.0]]}})
    from delayed_arm_sim.sweep import execute
    from delayed_arm_sim.sweep.runner import SweepOptions, sweep
    previous, execute.CONNECT_TIMEOUT = execute.CONNECT_TIMEOUT, 2.0
    try:
        code = sweep(SweepOptions(spec=spec, out=tmp_path / "out", progress=False,
                                  scheduler=f"tcp://127.0.0.1:{_free_port()}"))
    finally:
        execute.CONNECT_TIMEOUT = previous
    assert code == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot connect" in err, err


def test_sweep_bench_figures_are_measured_and_consistent():
    """No timing is judged here (the bench reports it); each figure is there and
    follows from the others."""
    from benchmarks.sweep import sweep_bench
    result = sweep_bench(duration=0.05, points_per_worker=1, workers=(1, 2))
    for n in ("1", "2"):
        fig = result["by_workers"][n]
        assert fig["points"] == int(n)
        assert fig["wall_s"] > 0 and fig["point_s"] > 0
        assert fig["throughput"] == pytest.approx(fig["points"] * 0.05 / fig["wall_s"])
        assert fig["overhead_of_10s_point"] == pytest.approx(
            fig["overhead_per_point_s"] / (fig["point_s"] * 10 / 0.05))
    assert result["speedup"] == pytest.approx(result["by_workers"]["2"]["throughput"]
                                              / result["by_workers"]["1"]["throughput"])


def test_bags_true_records_each_point_and_force_replaces_the_sweep(tmp_path):
    from experiment_helpers import read_with_rosbags
    spec = write_spec(tmp_path / "bags.yaml", {
        "duration": 0.02, "bags": True, "grid": {"controller.beta": [5.0, 10.0]}})
    out = tmp_path / "out"
    for attempt in ("first", "forced"):
        extra = ["--force"] if attempt == "forced" else []
        done = run_cli("sweep", spec, "--out", out, "--workers", 1, *extra, timeout=300)
        assert done.returncode == 0, done.stderr
    rows = read_table(out)
    bags = sorted(p.name for p in (out / "bags").iterdir())
    assert bags == ["point-00000", "point-00001"]
    for row, bag in zip(rows, bags):
        topics = read_with_rosbags(out / "bags" / bag)               # the independent reader
        commands = topics["/effort_command"][1]
        assert int(row["steps"]) == len(commands) == 100             # 0.02 s / 0.2 ms
        params = yaml.safe_load((out / "bags" / bag / "params.yaml").read_text())
        assert params["controller"]["ros__parameters"]["beta"] == json.loads(
            row["controller.beta"])


def test_a_shipped_spec_narrowed_by_set_and_its_delay_map(tmp_path):
    """--set and --duration cut the shipped network-delay spec down to one point
    (its relative base still found); the law × period × delay grid draws the delay
    map; `delay-map` writes beside its input, and never into the package's docs."""
    out = tmp_path / "one"
    done = run_cli("sweep", REPO / "config" / "sweeps" / "network_delay.yaml", "--out", out,
                   "--set", "controller.law=pd_gravity", "--set", "/**.control_period=0.0002",
                   "--set", "feedback_delay.delay=0", "--duration", "0.05",
                   "--workers", 1, "--no-progress", timeout=300)
    assert done.returncode == 0, done.stderr
    rows = read_table(out)
    assert [(r["controller.law"], r["/**.control_period"], r["feedback_delay.delay"], r["steps"],
             r["status"]) for r in rows] == [("pd_gravity", "0.0002", "0", "250", "ok")]
    assert (out / "sweep_delay_map.png").stat().st_size > 0
    assert load_spec(out / "spec.yaml").points()[0].tree == load_spec(
        REPO / "config" / "sweeps" / "network_delay.yaml", duration=0.05, sets={
            "controller.law": "pd_gravity", "/**.control_period": "0.0002",
            "feedback_delay.delay": "0"}).points()[0].tree

    mapped = run_cli("delay-map", out / "results.csv")
    assert mapped.returncode == 0, mapped.stderr
    assert "| pd_gravity |" in (out / "network_delay.md").read_text()
    assert (out / "network_delay.png").stat().st_size > 0

    docs = REPO / "docs" / "results"
    before = {p.name: p.read_bytes() for p in docs.iterdir()}
    refused = run_cli("delay-map", docs / "network_delay.csv")
    assert refused.returncode == 1
    assert "package's own docs" in one_line(refused.stderr, "delayed-arm delay-map: ")
    assert {p.name: p.read_bytes() for p in docs.iterdir()} == before


def test_the_first_sweep_into_an_empty_cache_compiles_once_and_says_so(tmp_path, monkeypatch,
                                                                      four_points):
    """Into an empty numba cache the sweep compiles the cores once, in its own
    process, saying so; the next sweep on that cache says nothing; same rows."""
    spec, out, _ = four_points
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    message = "compiling the cores (once per install)"
    first = run_cli("sweep", spec, "--out", tmp_path / "a", "--workers", 2, timeout=600)
    assert first.returncode == 0, first.stderr
    assert first.stderr.count(message) == 1, first.stderr
    again = run_cli("sweep", spec, "--out", tmp_path / "b", "--workers", 2, timeout=300)
    assert message not in again.stderr, again.stderr
    assert without_wall_time(read_table(tmp_path / "a")) == \
        without_wall_time(read_table(tmp_path / "b")) == without_wall_time(read_table(out))
