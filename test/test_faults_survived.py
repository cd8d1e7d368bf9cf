"""Faults survived and inputs refused in one line: the later rows of docs/FAULTS.md.

Real faults where they can be had: a small tmpfs for a full disk (root only),
a FIFO from os.mkfifo, real signals to the installed command.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import experiment_helpers as eh  # noqa: E402


def files_of(out: Path) -> dict:
    return {p.name: p.read_bytes() for p in out.iterdir()}


def lines_of(stderr: str, prefix: str = "delayed-arm") -> list[str]:
    assert "Traceback" not in stderr, stderr
    return [line for line in stderr.splitlines() if line.startswith(prefix)]


@contextlib.contextmanager
def small_disk(where: Path, size: str = "1500k"):
    """A tmpfs of ``size`` mounted at ``where`` (a real full disk); skip unless root."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    where.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                             capture_output=True, text=True)
    if mounted.returncode:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def a_run(out: Path, *args) -> dict:
    """A finished headless run in ``out``: its files."""
    done = eh.run_cli("run", "--headless", "--duration", "0.2", "--out", out, "--no-progress",
                      *args)
    assert done.returncode == 0, done.stderr
    return files_of(out)


def staged(out: Path) -> Path:
    """Where ``--force`` wrote the new run it did not put in place, as its last line says."""
    (place,) = [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.new-")]
    return place / out.name


# ------------------------------------------------ run --force keeps the old run


@pytest.mark.processes
def test_force_keeps_the_old_run_when_the_new_one_diverges(tmp_path):
    out = tmp_path / "o"
    before = a_run(out)
    cfg = tmp_path / "div.yaml"
    cfg.write_text("controller:\n  ros__parameters:\n    beta: 1.0e300\n")
    again = eh.run_cli("run", "--headless", "--config", cfg, "--duration", "1", "--out", out,
                       "--no-progress", "--force")
    assert again.returncode == 1
    diverged, kept = lines_of(again.stderr)
    assert "diverged" in diverged
    assert kept == f"delayed-arm run: {out}: the old run is kept; this run is in {staged(out)}"
    assert files_of(out) == before
    assert (staged(out) / "metadata.yaml").exists()


@pytest.mark.processes
def test_force_keeps_the_old_run_on_a_full_disk(tmp_path):
    with small_disk(tmp_path / "disk") as disk:
        out = disk / "base1"
        before = a_run(out)
        again = eh.run_cli("run", "--headless", "--duration", "4", "--out", out,
                           "--no-progress", "--force")
        assert again.returncode == 1
        full, kept = lines_of(again.stderr)
        assert "No space left on device" in full
        assert kept.endswith(f"the old run is kept; this run is in {staged(out)}")
        assert files_of(out) == before


@pytest.mark.processes
def test_force_keeps_the_old_run_on_ctrl_c(tmp_path):
    out = tmp_path / "o"
    before = a_run(out)
    proc = eh.start_cli("run", "--duration", "60", "--out", out, "--no-progress", "--force")
    try:
        eh.wait_for(lambda: list(tmp_path.glob(".o.new-*/o/*.mcap")), "the new run's bag", proc)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        eh.kill_all(proc)
    assert proc.returncode == 130
    assert lines_of(stderr)[-1].endswith(f"the old run is kept; this run is in {staged(out)}")
    assert files_of(out) == before


# ------------------------------------------------------------------- sweeps


def a_sweep(tmp_path, doc: str, name="s.yaml") -> Path:
    spec = tmp_path / name
    spec.write_text(doc)
    return spec


@pytest.mark.processes
def test_sweep_force_deletes_nothing_before_the_new_sweep_has_a_row(tmp_path, capsys):
    from delayed_arm_sim.sweep import execute
    from delayed_arm_sim.sweep.runner import SweepOptions, sweep
    spec = a_sweep(tmp_path, "duration: 0.01\ngrid:\n  controller.beta: [5.0, 10.0]\n")
    out = tmp_path / "out"
    done = eh.run_cli("sweep", spec, "--out", out, "--workers", 1, timeout=300)
    assert done.returncode == 0, done.stderr
    before = files_of(out)
    assert "sweep_line.png" in before and len(before["results.csv"].splitlines()) == 3
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    previous, execute.CONNECT_TIMEOUT = execute.CONNECT_TIMEOUT, 2.0
    try:
        code = sweep(SweepOptions(spec=spec, out=out, force=True, progress=False,
                                  scheduler=f"tcp://127.0.0.1:{port}"))
    finally:
        execute.CONNECT_TIMEOUT = previous
    assert code == 1 and "cannot connect" in capsys.readouterr().err
    assert files_of(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "s.yaml"]    # nothing beside


def _kill_the_worker(proc) -> None:
    """SIGKILL the sweep's Dask worker process once it runs a point (numba loaded)."""
    def worker():
        return [c for c in eh.descendants(proc.pid) if c.alive() and eh.has_loaded(c.pid, "numba")]
    eh.wait_for(worker, "a Dask worker running a point", proc, timeout=120)
    time.sleep(0.5)
    os.kill(worker()[0].pid, signal.SIGKILL)


@pytest.mark.processes
def test_a_point_lost_with_its_worker_is_run_again_by_resume(tmp_path):
    spec = a_sweep(tmp_path, "duration: 300.0\ngrid:\n  controller.beta: [5.0, 10.0]\n")
    out = tmp_path / "out"
    env = {**eh.cli_env(), "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    proc = subprocess.Popen([str(eh.DELAYED_ARM), "sweep", str(spec), "--out", str(out),
                             "--workers", "1", "--no-progress"], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _kill_the_worker(proc)
        _, stderr = proc.communicate(timeout=300)
    finally:
        eh.kill_all(proc)
    assert proc.returncode == 1
    (line,) = lines_of(stderr)
    assert "to run again with --resume" in line and "its worker died" in line, line
    lost = sum(r.split(",")[2] == "lost" for r in (out / "results.csv").read_text().splitlines())
    assert lost >= 1
    again = eh.run_cli("sweep", spec, "--out", out, "--workers", 1, "--resume", timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{lost} to run" in again.stderr
    rows = (out / "results.csv").read_text().splitlines()[1:]
    assert [r.split(",")[2] for r in rows] == ["ok", "ok"]


@pytest.fixture(scope="module")
def two_point_sweep(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep2")
    spec = a_sweep(tmp, "duration: 0.01\ngrid:\n  controller.beta: [5.0, 10.0]\n")
    done = eh.run_cli("sweep", spec, "--out", tmp / "out", "--workers", 1, timeout=300)
    assert done.returncode == 0, done.stderr
    return spec, tmp / "out"


def _damaged(two_point_sweep, tmp_path, damage):
    spec, finished = two_point_sweep
    out = tmp_path / "out"
    subprocess.run(["cp", "-r", str(finished), str(out)], check=True)
    results = out / "results.csv"
    lines = results.read_text().splitlines(keepends=True)
    damage(results, lines)
    return spec, out


@pytest.mark.processes
@pytest.mark.parametrize("damage", [
    lambda f, lines: f.write_text(lines[0] + lines[1].replace(",50,", ",1.5,") + lines[2]),
    lambda f, lines: f.write_text(lines[0] + lines[1].replace(",ok,,", ",ok,,abc") + lines[2]),
], ids=["steps 1.5", "a metric not a number"])
def test_resume_runs_again_a_row_that_does_not_parse(two_point_sweep, tmp_path, damage):
    spec, out = _damaged(two_point_sweep, tmp_path, damage)
    again = eh.run_cli("sweep", spec, "--out", out, "--workers", 1, "--resume", timeout=300)
    assert again.returncode == 0, again.stderr
    assert "1 of 2 points already" in again.stderr and "1 to run" in again.stderr


@pytest.mark.processes
@pytest.mark.parametrize("damage, needle", [
    (lambda f, lines: f.write_bytes(lines[0].encode() + b"0,\xff\xfe,ok\n"), "not UTF-8 text"),
    (lambda f, lines: f.write_bytes(os.urandom(4096)), "results.csv: "),
    (lambda f, lines: f.write_text(lines[0] + "0," + "x" * 200_000 + ",ok\n"),
     "not a results table"),
    (lambda f, lines: (f.unlink(), f.mkdir()), "not a regular file"),
], ids=["not utf-8", "random bytes", "a 200 kB cell", "a directory"])
def test_resume_over_a_damaged_results_table_is_one_line(two_point_sweep, tmp_path, damage,
                                                          needle):
    spec, out = _damaged(two_point_sweep, tmp_path, damage)
    again = eh.run_cli("sweep", spec, "--out", out, "--workers", 1, "--resume", timeout=300)
    assert again.returncode == 2
    (line,) = lines_of(again.stderr)
    assert needle in line, line


def _fill(disk: Path) -> None:
    """Fill the filesystem at ``disk`` to the last block."""
    with contextlib.suppress(OSError), open(disk / "filler", "wb") as f:
        while True:
            f.write(b"\0" * 4096)
            f.flush()


@pytest.mark.processes
def test_sweep_onto_a_full_disk_is_one_line(tmp_path):
    spec = a_sweep(tmp_path, "duration: 0.01\ngrid:\n  controller.beta: [5.0, 10.0]\n")
    with small_disk(tmp_path / "disk", "256k") as disk:
        (disk / "out").mkdir()
        _fill(disk)
        done = eh.run_cli("sweep", spec, "--out", disk / "out", "--workers", 1, timeout=300)
    assert done.returncode == 1
    (line,) = lines_of(done.stderr)
    assert "No space left on device" in line, line


# ------------------------------------------------------------------- report


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("runs")
    a_run(tmp / "A")
    eh.run_cli("run", "--headless", "--duration", "0.4", "--out", tmp / "B", "--no-progress")
    return tmp / "A", tmp / "B"


@pytest.mark.processes
def test_report_into_another_run_is_refused(two_runs):
    a, b = two_runs
    before = files_of(b)
    done = eh.run_cli("report", a, "--out", b)
    assert done.returncode == 1
    assert eh.one_line(done.stderr, "delayed-arm report: ") == (
        f"delayed-arm report: {b}: holds another run; its report is not replaced "
        f"(choose another --out)")
    assert files_of(b) == before


@pytest.mark.processes
def test_report_on_a_full_disk_leaves_each_file_whole(two_runs, tmp_path):
    """A's figures are larger than B's: written over B's in place on a full disk,
    a figure would be cut short; written beside and renamed, each stays whole."""
    a, b = two_runs
    with small_disk(tmp_path / "disk", "1m") as disk:
        report_dir = disk / "r"
        done = eh.run_cli("report", b, "--out", report_dir)
        assert done.returncode == 0, done.stderr
        _fill(disk)
        again = eh.run_cli("report", a, "--out", report_dir)
        assert again.returncode == 1
        assert "No space left on device" in eh.one_line(again.stderr, "delayed-arm report: ")
        after = files_of(report_dir)
    assert sorted(after) == sorted(n for n in files_of(b) if n.startswith(("fig", "metrics")))
    for name, data in after.items():
        if name.endswith(".png"):
            assert data.endswith(b"IEND\xaeB`\x82"), f"{name} is cut short"
    json.loads(after["metrics.json"])


# ---------------------------------------- files that are not files, YAML too deep or too big


@pytest.fixture(params=["fifo", "/dev/zero", "/dev/urandom", "directory"])
def not_a_file(request, tmp_path):
    if request.param == "fifo":
        os.mkfifo(tmp_path / "fifo")
        return tmp_path / "fifo"
    if request.param == "directory":
        (tmp_path / "d").mkdir()
        return tmp_path / "d"
    return Path(request.param)


@pytest.mark.processes
@pytest.mark.parametrize("command", [
    lambda f, tmp: [eh.DELAYED_ARM, "run", "--headless", "--config", f, "--out", tmp / "o"],
    lambda f, tmp: [eh.DELAYED_ARM, "sweep", f, "--out", tmp / "o"],
    lambda f, tmp: [eh.EXECUTABLES_DIR / "plant", "--ros-args", "--params-file", f],
    lambda f, tmp: [eh.EXECUTABLES_DIR / "recorder", "--ros-args", "-p", f"output:={tmp}/o",
                    "-p", f"config_file:={f}"],
], ids=["run --config", "sweep SPEC", "a node's --params-file", "the recorder's config_file"])
def test_a_file_that_is_not_a_regular_file_is_refused_at_once(tmp_path, not_a_file, command):
    done = subprocess.run(list(map(str, command(not_a_file, tmp_path))), env=eh.cli_env(),
                          capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert f"{not_a_file}: not a regular file" in done.stderr.strip().splitlines()[-1]


DEEP = "[" * 500 + "]" * 500
HUGE = "9" * 5000


@pytest.mark.processes
@pytest.mark.parametrize("where, text, needle", [
    ("config", f"controller:\n  ros__parameters:\n    beta: {DEEP}\n", "nested deeper than 64"),
    ("config", f"controller:\n  ros__parameters:\n    beta: {HUGE}\n", "integer beyond 64 bits"),
    ("config", "controller:\n  ros__parameters:\n    beta: 99999999999999999999\n",
     "integer beyond 64 bits"),
    ("spec", f"duration: 0.01\ngrid:\n  controller.beta: {DEEP}\n", "nested deeper than 64"),
    ("spec", f"duration: {HUGE}\ngrid:\n  controller.beta: [1.0]\n", "integer beyond 64 bits"),
    ("-p", "stop_after_steps:=99999999999999999999", "integer beyond 64 bits"),
    ("-p", f"topics:={DEEP}", "nested deeper than 64"),
])
def test_yaml_too_deep_or_integers_too_big_are_one_line(tmp_path, where, text, needle):
    if where == "-p":
        command = [eh.EXECUTABLES_DIR / "recorder", "--ros-args", "-p", f"output:={tmp_path}/o",
                   "-p", text]
    else:
        (tmp_path / "f.yaml").write_text(text)
        command = ([eh.DELAYED_ARM, "run", "--headless", "--config"] if where == "config"
                   else [eh.DELAYED_ARM, "sweep"]) + [tmp_path / "f.yaml", "--out", tmp_path / "o"]
    done = subprocess.run(list(map(str, command)), env=eh.cli_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert needle in done.stderr.strip().splitlines()[-1], done.stderr


@pytest.mark.processes
def test_a_bag_whose_metadata_nests_too_deep_is_one_line(two_runs, tmp_path):
    a, _ = two_runs
    subprocess.run(["cp", "-r", str(a), str(tmp_path / "bag")], check=True)
    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: " + DEEP + "\n")
    done = eh.run_cli("report", tmp_path / "bag")
    assert done.returncode == 1
    assert "nested deeper than 64" in eh.one_line(done.stderr, "delayed-arm report: ")


# ------------------------------------------------- accepted where it should be refused


@pytest.mark.processes
@pytest.mark.parametrize("section, key, value", [
    *[("plant", "duration", v) for v in ("abc", ".nan", ".inf", "[]", "null", "-1", "true")],
    *[("/**", "use_sim_time", v) for v in ("abc", "1", "null")],
])
@pytest.mark.parametrize("duration", [[], ["--duration", "0.01"]], ids=["", "--duration"])
def test_every_value_of_the_config_is_checked_also_those_the_run_sets(tmp_path, section, key,
                                                                      value, duration):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"{section}:\n  ros__parameters:\n    {key}: {value}\n")
    done = eh.run_cli("run", "--headless", "--no-bag", "--config", cfg, *duration,
                      "--out", tmp_path / "o", "--no-progress")
    assert done.returncode == 2
    assert f".{key}: must be" in eh.one_line(done.stderr)
    assert not (tmp_path / "o").exists()


@pytest.mark.processes
@pytest.mark.parametrize("out, needle", [
    ("", "must name a directory"),
    ("loop/x", "Symlink loop"),
    ("n" * 300, "File name too long"),
    ("/".join(["d" * 200] * 30), "File name too long"),
    ("earlier/inside", "is inside the run in"),
])
@pytest.mark.parametrize("force", [[], ["--force"]], ids=["", "--force"])
def test_an_out_that_cannot_be_a_run_directory_is_one_line(tmp_path, out, needle, force):
    (tmp_path / "loop").symlink_to("loop")
    (tmp_path / "earlier").mkdir()
    (tmp_path / "earlier" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    done = eh.run_cli("run", "--headless", "--duration", "0.01", "--out", out, *force,
                      "--no-progress", cwd=tmp_path)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert needle in done.stderr.strip().splitlines()[-1], done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["earlier", "loop"]


@pytest.mark.processes
@pytest.mark.parametrize("args, needle", [
    (["--headless", "--no-bag", "--viewer-topics"], "--viewer-topics: needs the bag"),
    (["--headless", "--foxglove-port", "8765"], "--foxglove-port: only with --foxglove"),
])
def test_flags_that_would_do_nothing_are_refused(tmp_path, args, needle):
    done = eh.run_cli("run", *args, "--duration", "0.01", "--out", tmp_path / "o",
                      "--no-progress")
    assert done.returncode == 2
    assert needle in done.stderr.strip().splitlines()[-1], done.stderr
    assert not (tmp_path / "o").exists()


# -------------------------------------------------------------------- bags


@pytest.mark.processes
def test_a_chunk_declaring_a_huge_length_is_one_damaged_chunk(tmp_path):
    import struct
    bag = tmp_path / "A"                            # 2 s: several chunks of /joint_states
    made = eh.run_cli("run", "--headless", "--duration", "2", "--out", bag, "--no-progress")
    assert made.returncode == 0, made.stderr
    mcap = bag / "A_0.mcap"
    data = bytearray(mcap.read_bytes())
    offset = 8                                      # after the magic: walk to the first chunk
    while data[offset] != 0x06:
        offset += 9 + struct.unpack_from("<Q", data, offset + 1)[0]
    struct.pack_into("<Q", data, offset + 1, 2**62)
    mcap.write_bytes(bytes(data))
    refused = eh.run_cli("report", bag, "--out", tmp_path / "r1")
    assert refused.returncode == 1
    assert f"damaged chunk at byte {offset}" in eh.one_line(refused.stderr, "delayed-arm report: ")
    recovered = eh.run_cli("report", bag, "--recover", "--out", tmp_path / "r2")
    assert recovered.returncode == 0, recovered.stderr
    assert json.loads((tmp_path / "r2" / "metrics.json").read_text())["damaged_chunks"] == 1
    played = eh.run_cli("play", bag, timeout=60)
    assert played.returncode == 0 and "Traceback" not in played.stderr, played.stderr


@pytest.mark.processes
def test_an_output_directory_removed_while_recording_is_one_line(tmp_path):
    out = tmp_path / "o"
    with eh.recording_run(out) as (proc, _):
        subprocess.run(["rm", "-rf", str(out)], check=True)
        _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1
    (line,) = lines_of(stderr, "delayed-arm run:")
    assert "its directory was removed or renamed" in line, line


@pytest.mark.processes
@pytest.mark.parametrize("address", ["garbage", "tcp://[::1", "inproc://x"])
def test_a_scheduler_that_is_not_an_address_is_refused_when_parsed(tmp_path, address):
    spec = a_sweep(tmp_path, "duration: 0.01\ngrid:\n  controller.beta: [5.0]\n")
    done = eh.run_cli("sweep", spec, "--out", tmp_path / "o", "--scheduler", address)
    assert done.returncode == 2
    assert "must be tcp://HOST:PORT" in done.stderr.strip().splitlines()[-1], done.stderr
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------- signals at start-up


@pytest.mark.processes
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"),
                                             (signal.SIGTERM, 143, "terminated")])
def test_a_signal_while_the_command_starts_is_one_line(tmp_path, sig, code, word):
    """Sent once the package is imported (its first module is open), before the
    run has a handler of its own."""
    proc = eh.start_cli("run", "--duration", "0.1", "--out", tmp_path / "o", "--no-progress")
    try:
        eh.wait_for(lambda: any("delayed_arm_sim" in str(p) for p in eh.open_files(proc.pid))
                    or eh.has_loaded(proc.pid, "yaml"), "the package's import", proc)
        proc.send_signal(sig)
        _, stderr = proc.communicate(timeout=60)
    finally:
        eh.kill_all(proc)
    assert proc.returncode == code
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert lines[-1].startswith("delayed-arm") and word in lines[-1], stderr
    assert "Traceback" not in stderr and "Fatal Python error" not in stderr


@pytest.mark.processes
def test_ctrl_c_in_the_report_phase_is_130_and_keeps_the_run(tmp_path):
    out = tmp_path / "o"
    proc = eh.start_cli("run", "--duration", "4", "--out", out, "--no-progress")
    try:
        # params.yaml goes in beside the bag once the loop has ended: then the report starts
        eh.wait_for(lambda: (out / "params.yaml").exists(), "the finished run", proc, 120)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        eh.kill_all(proc)
    assert proc.returncode == 130, stderr
    (line,) = lines_of(stderr, "delayed-arm run:")
    assert line.startswith(f"delayed-arm run: interrupted; the run is in {out}"), line
    assert eh.run_cli("report", out).returncode == 0          # the bag is whole
