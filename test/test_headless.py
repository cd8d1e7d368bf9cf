"""The compiled loop as a sweep and a quick study use it: ``evaluate``, ``--no-bag``,
no rclpy, and the compiled cache where the install is read-only.

``evaluate``'s metrics are checked against ``report`` of a headless bag of the
same run (the bag decoded by the report's own CDR readers, an independent
route from the arrays), and the paper's figures of issue 3.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import experiment_helpers as eh
from delayed_arm_sim.core.params import ParameterError, parameter_tree
from delayed_arm_sim.run.headless import evaluate

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("delayed_arm_sim", "reference_gen", "adaptive_nn_controller")
installed = pytest.mark.skipif(not eh.DELAYED_ARM.exists(), reason="needs make install")


@pytest.fixture(scope="module")
def two_seconds():
    return evaluate(parameter_tree(), 2.0)


def test_evaluate_gives_the_paper_figures(two_seconds):
    m = two_seconds
    assert m["status"] == "ok" and m["error"] is None
    assert m["steps"] == 10_000 and m["sim_duration"] == pytest.approx(2.0)
    assert m["control_period"] == 2e-4
    # issue 3: tracking well below 5e-3 rad in the second half, |u| below 15 N m after 1 s
    assert 0 < m["rms_tracking_error"] < 5e-3 and m["max_tracking_error"] < 6e-3
    assert 0 < m["max_abs_effort_after_1s"] < 15.0 < m["max_abs_effort"]
    assert m["wall_time"] > 0 and m["real_time_factor"] == pytest.approx(2.0 / m["wall_time"])
    assert m["topic_counts"]["/joint_states"] == 10_000
    assert m["topic_counts"]["/controller/diagnostics"] == 2_000


@pytest.mark.processes
@installed
def test_evaluate_agrees_with_the_report_of_a_headless_bag(two_seconds, tmp_path):
    """Every metrics.json key but the wall time agrees with ``run --headless`` + report."""
    out = tmp_path / "run"
    result = eh.run_cli("run", "--headless", "--duration", "2", "--out", out, "--no-progress")
    assert result.returncode == 0, result.stderr
    reported = json.loads((out / "metrics.json").read_text())
    mine = dict(two_seconds)
    assert (mine.pop("status"), mine.pop("error")) == ("ok", None)
    for key in ("wall_time", "real_time_factor"):
        mine.pop(key), reported.pop(key)
    assert mine == reported


def test_evaluate_reports_divergence_in_one_line():
    """T_s = 0.5 ms diverges within the first second (docs/MODEL.md)."""
    tree = parameter_tree({"/**": {"ros__parameters": {"control_period": 5e-4}}})
    m = evaluate(tree, 1.0)
    assert m["status"] == "diverged"
    assert "\n" not in m["error"] and m["error"].startswith("plant diverged at t = ")
    assert 0 < m["steps"] < 2000


@pytest.mark.parametrize("tree, duration, words", [
    (parameter_tree(), 0.0, "duration"),
    (parameter_tree(), 1e-5, "duration"),
    ({**parameter_tree(), "controller": {**parameter_tree()["controller"], "k1": [1.0]}},
     1.0, "controller.k1"),
])
def test_evaluate_refuses_bad_input(tree, duration, words):
    with pytest.raises(ParameterError) as exc:
        evaluate(tree, duration)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_evaluate_leaves_the_tree_alone():
    tree = parameter_tree()
    before = json.dumps(tree, sort_keys=True)
    evaluate(tree, 0.01)
    assert json.dumps(tree, sort_keys=True) == before


# ---------------------------------------------------------------- no rclpy

NO_RCLPY = ("import sys\n"
            "sys.modules['rclpy'] = None      # import rclpy now raises ImportError\n")


@pytest.mark.processes
def test_evaluate_and_no_bag_run_without_rclpy(tmp_path):
    script = NO_RCLPY + (
        "import json\n"
        "from delayed_arm_sim.core.params import parameter_tree\n"
        "from delayed_arm_sim.run.headless import evaluate\n"
        "from delayed_arm_sim.cli import main\n"
        "m = evaluate(parameter_tree(), 0.2)\n"
        "code = main(['run', '--headless', '--no-bag', '--duration', '0.2', '--out', 'run',\n"
        "             '--no-progress'])\n"
        "loaded = [name for name in sys.modules\n"
        "          if name.startswith('rclpy') and sys.modules[name]]\n"
        "print(json.dumps({'code': code, 'steps': m['steps'], 'loaded': loaded}))\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {"code": 0, "steps": 1000, "loaded": []}
    assert (tmp_path / "run" / "metrics.json").exists()


# ---------------------------------------------------------------- --no-bag


@pytest.mark.processes
@installed
def test_no_bag_writes_metrics_and_figures_only(tmp_path):
    out = tmp_path / "quick"
    result = eh.run_cli("run", "--headless", "--no-bag", "--duration", "0.5", "--out", out,
                        "--no-progress")
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "metrics.json" in names and "params.yaml" in names
    assert any(n.endswith(".png") for n in names)
    assert not any(n.endswith(".mcap") or n == "metadata.yaml" for n in names)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == eh.steps_of(0.5)
    # --no-report: metrics.json alone
    result = eh.run_cli("run", "--headless", "--no-bag", "--no-report", "--duration", "0.1",
                        "--out", out, "--force", "--no-progress")
    assert result.returncode == 0, result.stderr
    assert not any(p.suffix == ".png" for p in out.iterdir())


@pytest.mark.processes
@installed
def test_no_bag_needs_headless(tmp_path):
    result = eh.run_cli("run", "--no-bag", "--duration", "0.1", "--out", tmp_path / "x")
    assert result.returncode == 2
    assert "--no-bag" in eh.one_line(result.stderr)


# ---------------------------------------------------------------- the compiled cache


def read_only(install: Path, argv: list) -> list:
    """``argv`` run where ``install`` cannot be written: root writes through any mode
    bits, so for root a read-only bind mount in a mount namespace of its own."""
    if os.geteuid() != 0:
        for path in [install, *install.rglob("*")]:
            path.chmod(0o555 if path.is_dir() else 0o444)
        return argv
    if shutil.which("unshare") is None:
        pytest.skip("running as root without unshare")
    return ["unshare", "-m", "sh", "-c",
            'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && exec "$@"',
            str(install), *argv]


@pytest.mark.processes
def test_cache_falls_back_to_the_user_cache_where_the_install_is_read_only(tmp_path):
    """A copy of the packages that cannot be written to: the compiled code goes to
    $XDG_CACHE_HOME/delayed_arm_sim, and a second process loads it from there."""
    install = tmp_path / "install"
    for name in PACKAGES:
        shutil.copytree(ROOT / name, install / name,
                        ignore=shutil.ignore_patterns("__pycache__"))
    cache_home = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(install), XDG_CACHE_HOME=str(cache_home))
    argv = read_only(install, [
        sys.executable, "-c",
        "import os\n"
        "from delayed_arm_sim.core.params import experiment_configs, parameter_tree\n"
        "from delayed_arm_sim.core import simulator\n"
        "simulator.PlantSimulator(experiment_configs(parameter_tree())[0]).step(1.0, 0.0)\n"
        "print(os.environ['NUMBA_CACHE_DIR'])\n"
        "print('hit' if sum(simulator.plant_step.stats.cache_hits.values()) else 'miss')\n"])
    try:
        if os.geteuid() == 0:             # the mount itself works here, or skip
            probe = subprocess.run([*argv[:6], "touch", str(install / "probe")],
                                   capture_output=True, text=True)
            if probe.returncode == 0 or "Read-only" not in probe.stderr:
                pytest.skip(f"no read-only bind mount here: {probe.stderr.strip()}")
        runs = [subprocess.run(argv, env=env, cwd=tmp_path, capture_output=True, text=True,
                               timeout=600) for _ in range(2)]
    finally:
        for path in [install, *install.rglob("*")]:
            path.chmod(0o755 if path.is_dir() else 0o644)
    for run in runs:
        assert run.returncode == 0, run.stderr
    first, second = (run.stdout.split() for run in runs)
    assert first[0] == second[0]
    assert Path(first[0]).parent == cache_home / "delayed_arm_sim"
    assert first[1] == "miss" and second[1] == "hit"
    assert any(Path(first[0]).rglob("*.nbi"))           # numba's cache index files
    assert not list(install.rglob("*.nbi"))


def test_every_module_with_compiled_functions_keys_the_cache(tmp_path):
    """The cache directory's hash covers each module that imports ``njit``, so
    editing any of them (here the arm model, which a hand-kept list missed)
    starts a fresh cache instead of loading stale machine code."""
    import shutil

    from delayed_arm_sim.core import jit

    root = tmp_path / "site"
    for package in jit.PACKAGES:
        shutil.copytree(eh.REPO / package, root / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    uses = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")
                  if "from delayed_arm_sim.core.jit import njit" in p.read_text())
    assert "delayed_arm_sim/core/arm_model.py" in uses
    assert jit.compiled_sources(root) == sorted({*uses, "delayed_arm_sim/core/jit.py"})
    before = jit.sources_hash(root)
    model = root / "delayed_arm_sim/core/arm_model.py"
    model.write_text(model.read_text() + "\n# edited\n")
    assert jit.sources_hash(root) != before
