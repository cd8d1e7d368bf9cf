"""conftest's tier check: a test that does what its markers do not declare fails.

A pytest of its own runs four tests with conftest as its plugin: a Python
child started by subprocess and one by multiprocessing's spawn, undeclared;
an rclpy context, undeclared; and the same, declared.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.processes

HERE = Path(__file__).resolve().parent

TESTS = '''
import multiprocessing
import os
import subprocess
import sys

import pytest
import rclpy


def start_python():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


def spawn_python():
    child = multiprocessing.get_context("spawn").Process(target=os.getpid)
    child.start()
    child.join()


def create_context():
    context = rclpy.Context()
    context.init()
    context.shutdown()


def test_python_undeclared():
    start_python()


def test_spawn_undeclared():
    spawn_python()


def test_context_undeclared():
    create_context()


@pytest.mark.processes
@pytest.mark.ros
def test_all_declared():
    start_python()
    spawn_python()
    create_context()
'''


def test_what_a_test_does_undeclared_fails_it_naming_what_and_the_marker(tmp_path):
    (tmp_path / "test_sample.py").write_text(TESTS)
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "conftest", "-p", "no:cacheprovider", "-vv",
         "-c", str(HERE.parent / "pytest.ini"), "--rootdir", str(tmp_path), "test_sample.py"],
        cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(HERE)), capture_output=True,
        text=True, timeout=120)
    failed = sorted(line for line in done.stdout.splitlines() if line.startswith("FAILED"))
    assert [line.split(" - ")[0] for line in failed] == [
        "FAILED test_sample.py::test_context_undeclared",
        "FAILED test_sample.py::test_python_undeclared",
        "FAILED test_sample.py::test_spawn_undeclared"], done.stdout + done.stderr
    assert "creates an rclpy context but is not marked ros" in failed[0]
    assert f"starts {sys.executable} -c pass but is not marked processes" in failed[1]
    assert "multiprocessing" in failed[2] and "not marked processes" in failed[2]
    assert "3 failed, 1 passed" in done.stdout
