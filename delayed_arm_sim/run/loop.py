"""What the three ways of driving the loop (in-process, ``--processes``,
``--headless``) share: the stop flag, the relays' rerouting, and the outcome
they hand back to ``run``."""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass

from delayed_arm_sim.interface.topics import DELAY_ROUTES, LOOP_TOPICS

INTERRUPTED = "interrupted; the bag holds what was recorded"
INTERRUPTED_NO_BAG = "interrupted before the recorder had started; no bag was written"


class RunError(RuntimeError):
    """A run that could not be carried out; its text is one line."""


@dataclass
class LoopOutcome:
    exit_code: int                     # 0 done, 1 failed (divergence, timeout), 130 interrupted
    error: str | None = None
    steps: int | None = None           # commands the plant took, when known
    metrics: dict | None = None        # already computed (run --headless)
    recorded: dict | None = None       # {topic: log times} written (run --headless)


class StopRequest:
    """Ctrl-C and SIGTERM set this flag instead of raising.

    An exception raised at an arbitrary point could land inside the MCAP
    writer and leave a half-written record in the bag; the loops poll the
    flag between steps instead, and finish the bag cleanly.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum = None
        self._previous = {}

    def _handle(self, signum, frame):
        self.signum = signum

    def __bool__(self):
        return self.signum is not None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = {sig: signal.signal(sig, self._handle) for sig in self.SIGNALS}
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


# A section ``feedback_delay`` or ``command_delay`` with ``model`` other than
# ``none`` (``params.transport_delay_configs``) puts a relay node ``delay`` of
# that name into the run: the controller then reads
# ``/feedback_delay/joint_states`` instead of ``/joint_states``, the plant
# ``/command_delay/effort_command`` instead of ``/effort_command`` (ROS
# remapping); the originals and the delayed copies are all recorded.

#: The node whose input each relay replaces.
RECEIVER = {"feedback_delay": "controller", "command_delay": "plant"}


def remappings(relays: dict, node: str) -> list[str]:
    """``-r`` arguments (after ``--ros-args``) that reroute ``node`` through its relay."""
    args = []
    for name in relays:
        if RECEIVER[name] == node:
            source, delayed = DELAY_ROUTES[name]
            args += ["-r", f"{source}:={delayed}"]
    return args


def node_cli_args(relays: dict, node: str):
    """``cli_args`` for an in-process node (None: no remapping)."""
    args = remappings(relays, node)
    return ["--ros-args", *args] if args else None


def recorded_topics(relays: dict) -> list[str]:
    """The loop topics and the delayed copies of the active relays."""
    return [*LOOP_TOPICS, *(DELAY_ROUTES[name][1] for name in relays)]
