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
    printed above the bar with ``tqdm.write``, so a log line never lands in
    the middle of the bar and the bar is redrawn below it.
    """

    def __init__(self, enabled: bool, total_s: float):
        self._bar = None
        self._relay = None
        self._t0 = time.monotonic()
        self._last = 0.0
        if enabled:
            from tqdm import tqdm
            self._relay = _StderrRelay()
            terminal = self._relay.terminal
            self._bar = tqdm(total=round(total_s, 6), unit="sim s", file=terminal,
                             bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s "
                                        "[{elapsed}<{remaining}{postfix}]")
            self._relay.start(lambda line: tqdm.write(line, file=terminal))

    def update(self, sim_s: float):
        if self._bar is None:
            return
        self._bar.update(sim_s - self._last)
        self._last = sim_s
        wall = time.monotonic() - self._t0
        if wall > 0:
            self._bar.set_postfix_str(f"RTF {sim_s / wall:.2f}", refresh=False)

    def close(self):
        if self._relay is not None:
            self._relay.stop()            # the last log lines still above the bar
        if self._bar is not None:
            self._bar.close()
        if self._relay is not None:
            self._relay.terminal.close()
            self._relay = None
        self._bar = None


class _StderrRelay:
    """File descriptor 2 into a pipe, each line handed to ``emit`` by a thread;
    ``terminal`` writes to the real stderr.  ``stop`` puts fd 2 back."""

    def __init__(self):
        sys.stderr.flush()
        self._saved = os.dup(2)
        self.terminal = os.fdopen(os.dup(self._saved), "w", buffering=1,
                                  encoding="utf-8", errors="replace")
        self._read, write = os.pipe()
        os.dup2(write, 2)
        os.close(write)
        self._thread = None

    def start(self, emit):
        def pump():
            with os.fdopen(self._read, "rb") as pipe:
                for raw in pipe:
                    emit(raw.decode("utf-8", errors="replace").rstrip("\n"))

        self._thread = threading.Thread(target=pump, name="stderr-relay", daemon=True)
        self._thread.start()

    def stop(self):
        sys.stderr.flush()
        os.dup2(self._saved, 2)          # the pipe's last writer closes: the pump ends
        os.close(self._saved)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
