"""`ros2 run delayed_arm_sim NAME` resolves, in a colcon install and in the
pip-installed virtual environment (docs/INTERFACES.md, "ROS 2 package").

There is no `ros2` CLI here, so ``ROS2_RUN`` below does what `ros2 run` does
(ros2run.api.get_executable_path): ament_index_python's package prefix, then
the executable file ``<prefix>/lib/<package>/<name>``, then exec it.
Select these tests alone with ``pytest -m packaging``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytestmark = pytest.mark.packaging

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "delayed_arm_sim"
PYTHON_PACKAGES = ("delayed_arm_sim", "reference_gen", "adaptive_nn_controller")
EXECUTABLES = ("controller", "delay", "player", "plant", "recorder", "reference")
INDEX_MARKER = Path("share", "ament_index", "resource_index", "packages", PACKAGE)

#: `ros2 run PACKAGE NAME ARGS...`, as a Python program.
ROS2_RUN = """
import os, sys
from ament_index_python.packages import get_package_prefix
package, name, *args = sys.argv[1:]
path = os.path.join(get_package_prefix(package), "lib", package, name)
if not (os.path.isfile(path) and os.access(path, os.X_OK)):
    sys.exit(f"No executable found: {path}")
os.execv(path, [path, *args])
"""

#: A parameter file the plant must refuse at start: link_mass needs 2 values.
BAD_PLANT_PARAMS = "plant:\n  ros__parameters:\n    link_mass: [1.0]\n"


def executables_found(prefix_path: str, monkeypatch) -> dict[str, Path]:
    """NAME -> the file `ros2 run delayed_arm_sim NAME` would run."""
    from ament_index_python.packages import get_package_prefix

    monkeypatch.setenv("AMENT_PREFIX_PATH", prefix_path)
    prefix = Path(get_package_prefix(PACKAGE))
    return {name: prefix / "lib" / PACKAGE / name for name in EXECUTABLES}


def assert_refuses_bad_parameter(command: list[str], env: dict, tmp_path: Path):
    """The plant starts (imports, inits rclpy, reads its parameters) and
    stops on the bad one with a one-line error and exit status 2."""
    params = tmp_path / "bad_plant.yaml"
    params.write_text(BAD_PLANT_PARAMS)
    done = subprocess.run(
        [*command, "plant", "--ros-args", "--params-file", str(params)],
        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    assert len(lines) == 1 and "link_mass" in lines[0], done.stderr


def source_modules() -> dict[str, bytes]:
    """Every module of the three Python packages in this tree, by relative path."""
    return {str(path.relative_to(REPO)): path.read_bytes()
            for package in PYTHON_PACKAGES
            for path in sorted((REPO / package).rglob("*.py"))
            if "__pycache__" not in path.parts}


def installed_modules(site_packages: Path) -> dict[str, bytes]:
    return {str(path.relative_to(site_packages)): path.read_bytes()
            for package in PYTHON_PACKAGES
            for path in sorted((site_packages / package).rglob("*.py"))
            if "__pycache__" not in path.parts}


def colcon_command() -> str:
    beside = Path(sys.executable).with_name("colcon")
    found = str(beside) if beside.exists() else shutil.which("colcon")
    if found is None:
        pytest.skip("colcon not installed (it comes with the test extras: "
                    "pip install '.[test]')")
    return found


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory) -> Path:
    """A workspace with this repository in src/, after `colcon build`."""
    colcon = colcon_command()
    workspace = tmp_path_factory.mktemp("ws")
    shutil.copytree(REPO, workspace / "src" / PACKAGE, symlinks=True,
                    ignore=shutil.ignore_patterns(
                        ".git", ".venv", "build", "install", "log", "runs",
                        "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis"))
    env = {**os.environ, "COLCON_HOME": str(workspace / ".colcon")}
    done = subprocess.run(
        [colcon, "build", "--base-paths", "src", "--event-handlers", "console_direct+"],
        cwd=workspace, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return workspace / "install"


def sourced_environment(install: Path) -> dict:
    """os.environ after `. install/local_setup.sh`, as a ROS user would have it."""
    done = subprocess.run(
        ["sh", "-c", '. "$1/local_setup.sh" && env -0', "sh", str(install)],
        capture_output=True, text=True, timeout=60, check=True)
    return dict(item.split("=", 1) for item in done.stdout.split("\0") if "=" in item)


def test_colcon_install_resolves_every_executable(colcon_install, monkeypatch):
    prefix = colcon_install / PACKAGE
    assert (prefix / INDEX_MARKER).is_file()
    assert (prefix / "share" / PACKAGE / "package.xml").is_file()
    assert (prefix / "share" / PACKAGE / "config" / "paper.yaml").is_file()
    found = executables_found(str(prefix), monkeypatch)
    for name, path in found.items():
        assert path.is_file() and os.access(path, os.X_OK), name
    # setuptools' own console scripts, and nothing else, in lib/delayed_arm_sim
    installed = sorted(p.name for p in (prefix / "lib" / PACKAGE).iterdir())
    assert installed == sorted([*EXECUTABLES, "delayed-arm"])
    for path in found.values():
        assert path.read_text().startswith("#!") and "console_scripts" in path.read_text()


def test_colcon_install_holds_every_module(colcon_install):
    prefix = colcon_install / PACKAGE
    (site_packages,) = prefix.glob("lib/python3*/site-packages")
    assert installed_modules(site_packages) == source_modules()


def test_colcon_install_runs_a_node(colcon_install, tmp_path):
    env = sourced_environment(colcon_install)
    prefix = str(colcon_install / PACKAGE)
    assert env["AMENT_PREFIX_PATH"].split(os.pathsep)[0] == prefix
    site = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p.startswith(prefix)]
    assert site, "local_setup.sh puts the install's site-packages on PYTHONPATH"
    assert_refuses_bad_parameter([sys.executable, "-c", ROS2_RUN, PACKAGE], env, tmp_path)


def test_colcon_install_caches_the_compiled_cores_in_the_install(colcon_install, tmp_path):
    """A node's core compiled once in the colcon install is loaded from there next time."""
    env = sourced_environment(colcon_install)
    env.pop("NUMBA_CACHE_DIR", None)
    env["XDG_CACHE_HOME"] = str(tmp_path / "user-cache")      # must stay unused
    script = ("import os\n"
              "from delayed_arm_sim.core.params import experiment_configs, parameter_tree\n"
              "from delayed_arm_sim.core import simulator\n"
              "simulator.PlantSimulator(experiment_configs(parameter_tree())[0])\n"
              "print(os.environ['NUMBA_CACHE_DIR'], simulator.__file__)\n"
              "print(sum(simulator.plant_step.stats.cache_hits.values()))\n")
    runs = [subprocess.run([sys.executable, "-c", script], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=600, check=True).stdout.split()
            for _ in range(2)]
    cache, module, _ = runs[0]
    (site_packages,) = (colcon_install / PACKAGE).glob("lib/python3*/site-packages")
    assert Path(module).resolve().is_relative_to(site_packages.resolve())
    assert Path(cache).parent == site_packages / PACKAGE / "__pycache__"
    assert any(Path(cache).rglob("*.nbi"))
    assert int(runs[1][2]) > 0                                  # loaded, not compiled
    assert not (tmp_path / "user-cache").exists()


@pytest.fixture
def venv_prefix() -> Path:
    prefix = Path(sys.prefix)
    if not (prefix / INDEX_MARKER).is_file():
        pytest.skip(f"{PACKAGE} is not pip-installed in this interpreter's prefix "
                    f"({prefix}); `make test` runs the tests in .venv, where it is")
    return prefix


def test_venv_resolves_every_executable(venv_prefix, monkeypatch):
    found = executables_found(str(venv_prefix), monkeypatch)
    for name, path in found.items():
        assert path.is_file() and os.access(path, os.X_OK), name
    assert sorted(p.name for p in (venv_prefix / "lib" / PACKAGE).iterdir()) == sorted([*EXECUTABLES, "delayed-arm"])
    # on PATH: the umbrella command only, not five generic node names
    assert (venv_prefix / "bin" / "delayed-arm").is_file()
    assert not any((venv_prefix / "bin" / name).exists() for name in EXECUTABLES)
    assert (venv_prefix / "share" / PACKAGE / "config" / "paper.yaml").is_file()


def test_venv_holds_this_source_tree(venv_prefix):
    """The tests import the source tree, the executables the installed copy:
    `make test` re-installs on any change so that the two are the same."""
    import delayed_arm_sim

    site_packages = Path(sysconfig.get_paths()["purelib"])
    assert Path(delayed_arm_sim.__file__).resolve().parent.parent != site_packages.resolve()
    assert installed_modules(site_packages) == source_modules(), (
        "the installed copy differs from the source tree: run `make install`")


def test_venv_runs_a_node(venv_prefix, tmp_path):
    # no sourcing, no PYTHONPATH: only the prefix on AMENT_PREFIX_PATH
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    env["AMENT_PREFIX_PATH"] = str(venv_prefix)
    assert_refuses_bad_parameter(
        [str(venv_prefix / "bin" / "python"), "-c", ROS2_RUN, PACKAGE], env, tmp_path)
