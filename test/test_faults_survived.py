"""Faults survived and inputs refused in one line: the later rows of docs/FAULTS.md.

Real faults where they can be had: a small tmpfs for a full disk (root only),
a FIFO from os.mkfifo, real signals to the installed command.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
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
