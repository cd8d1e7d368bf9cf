"""examples/sliding_mode, the plug-in law a researcher copies: docs/LAWS.md
shows its files as they are, and once pip-installed into this environment
it runs by its entry-point name in the graph, headless and in a sweep."""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "sliding_mode"
CLI = Path(sys.executable).with_name("delayed-arm")
FIRST: dict = {}


def test_the_guide_shows_the_example_files_as_they_are():
    guide = (REPO / "docs" / "LAWS.md").read_text()
    blocks = re.findall(r"```\w+\n(.*?)```", guide, re.S)
    for name in ("sliding_mode.py", "pyproject.toml", "params.yaml", "compare.yaml",
                 "delay_map.yaml"):
        assert (EXAMPLE / name).read_text() in blocks, name
    code = (EXAMPLE / "sliding_mode.py").read_text()
    assert len(code.splitlines()) < 100


@pytest.fixture(scope="module")
def installed():
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", str(EXAMPLE)], check=True, timeout=300)


def run(*args, timeout=600):
    return subprocess.run([str(CLI), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.packaging
@pytest.mark.processes
@pytest.mark.parametrize("mode", [[], ["--processes"], ["--headless"], ["--headless", "--no-bag"]],
                         ids=["graph", "processes", "headless", "no-bag"])
def test_the_installed_example_runs_in_every_mode(installed, tmp_path, mode):
    done = run("run", "--config", EXAMPLE / "params.yaml", "--duration", "0.2", *mode,
               "--out", tmp_path / "run", "--no-progress")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["steps"] == 1000 and 0 < metrics["rms_tracking_error"] < 0.5
    # lockstep is deterministic: every mode gives the first mode's numbers
    first = FIRST.setdefault("metrics", metrics)
    assert metrics["rms_tracking_error"] == first["rms_tracking_error"]
    assert metrics["max_abs_effort"] == first["max_abs_effort"]
    assert metrics["diagnostics_labels"] == ["s.joint1", "s.joint2"]
    assert (tmp_path / "run" / "fig5_diagnostics.png").stat().st_size > 10_000


@pytest.mark.packaging
@pytest.mark.processes
def test_the_installed_example_sweeps_beside_the_shipped_laws(installed, tmp_path):
    spec = yaml.safe_load((EXAMPLE / "compare.yaml").read_text())
    spec.update(base=str(EXAMPLE / spec["base"]), duration=0.2)
    (tmp_path / "spec.yaml").write_text(yaml.safe_dump(spec))
    done = run("sweep", tmp_path / "spec.yaml", "--workers", "1", "--out", tmp_path / "sweep",
               "--no-progress")
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "sweep" / "results.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [r["controller.law"] for r in rows] == [
        "adaptive_nn", "pd_gravity", "computed_torque", "sliding_mode"]
    assert all(r["status"] == "ok" for r in rows)
    assert len({r["rms_tracking_error"] for r in rows}) == 4     # four different laws ran
