"""The run's progress bar over simulated time, with ROS log lines above it."""

from __future__ import annotations

import os
import sys
import threading
import time


class Progress:
    """A tqdm bar over simulated time with the real-time factor; silent when off.

    While the bar is shown, whatever is written to file descriptor 2 (ROS log
    lines from rcutils' C code, Python's stderr) goes through a pipe and is
    printed above the bar with ``tqdm.write`` by a thread, so a log line never
    lands in the middle of the bar and the bar is redrawn below it.
    """

    def __init__(self, enabled: bool, total_s: float):
        self._bar = None
        self._t0 = time.monotonic()
        self._last = 0.0
        if not enabled:
            return
        from tqdm import tqdm
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._terminal = os.fdopen(os.dup(self._saved), "w", buffering=1,
                                   encoding="utf-8", errors="replace")
        read, write = os.pipe()
        os.dup2(write, 2)
        os.close(write)
        self._bar = tqdm(total=round(total_s, 6), unit="sim s", file=self._terminal,
                         bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s "
                                    "[{elapsed}<{remaining}{postfix}]")

        def pump():
            with os.fdopen(read, "rb") as pipe:
                for raw in pipe:
                    line = raw.decode("utf-8", errors="replace").rstrip("\n")
                    tqdm.write(line, file=self._terminal)

        self._pump = threading.Thread(target=pump, name="stderr-relay", daemon=True)
        self._pump.start()

    def update(self, sim_s: float):
        if self._bar is None:
            return
        self._bar.update(sim_s - self._last)
        self._last = sim_s
        wall = time.monotonic() - self._t0
        if wall > 0:
            self._bar.set_postfix_str(f"RTF {sim_s / wall:.2f}", refresh=False)

    def close(self):
        if self._bar is None:
            return
        sys.stderr.flush()
        os.dup2(self._saved, 2)           # the pipe's last writer closes: the pump ends
        os.close(self._saved)
        self._pump.join(timeout=2.0)      # the last log lines still above the bar
        self._bar.close()
        self._terminal.close()
        self._bar = None
