"""The progress bar and log lines do not write over each other.

A child process shows the bar (forced on; its stderr is a pipe here), logs
through rclpy (rcutils' C code writes to file descriptor 2) and through
Python's stderr while the bar is up.  Every log line must start a line of
its own: the text after the last carriage return before it is the log line
alone, not the bar followed by the log.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import sys
import rclpy
from rclpy.logging import get_logger
from delayed_arm_sim.run.progress import Progress

bar = Progress(True, 1.0)
bar.update(0.3)
get_logger("plant").info("LOGLINE-from-rcutils")
bar.update(0.5)
print("LOGLINE-from-python", file=sys.stderr, flush=True)
bar.update(0.7)
bar.close()
print("after-close", file=sys.stderr, flush=True)
"""


@pytest.mark.processes
def test_log_lines_are_printed_above_the_bar_not_into_it():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env["RCUTILS_CONSOLE_OUTPUT_FORMAT"] = "[{severity}] [{name}]: {message}"
    proc = subprocess.run(
        [sys.executable, "-c", CHILD], cwd=REPO, env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr
    assert "sim s" in err  # the bar was drawn
    segments = err.split("\n")
    logs = [s for s in segments if "LOGLINE" in s]
    assert len(logs) == 2, err
    for segment in logs:
        shown = segment.split("\r")[-1]
        assert shown.startswith(("[INFO] [plant]: LOGLINE", "LOGLINE-from-python")), repr(segment)
    assert "after-close" in segments
