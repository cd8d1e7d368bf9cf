"""The ``recorder`` node: every loop message, as received, into a rosbag2 MCAP bag.

Subscriptions are serialized (``raw=True``): the CDR bytes go straight into the
bag, with the message's simulated stamp as log time, read from the bytes
themselves (a builtin_interfaces/Time opens Clock and every Header; every loop
topic carries one).

Parameters (the table's ``recorder`` section, README "Parameters"):
``output`` (bag directory, required), ``topics`` (default: all loop topics),
``config_file`` or ``config_text`` (the run's parameter YAML, stored as MCAP
metadata ``delayed_arm_sim/config``), ``stop_after_steps``.  Without
``stop_after_steps`` it stops by itself at the run's end: once the plant has
published its end on ``/run_end`` and it holds every message the run's nodes
announce there (``...; complete``); a recorder that joined too late to get
them all (the writers' histories hold the last 20,000 of each topic) says
``missed N of M /topic`` and exits 1.  ``close()`` (also on
SIGINT/SIGTERM) finishes the bag and adds ``delayed_arm_sim/run``: wall time
between first and last message and per-topic counts.  Once subscribed it logs
``recording ...`` at INFO.

Made with ``intra_process=True`` (the in-process run) it subscribes to
nothing: the loop nodes of its process hand it what they publish
(``callback_for``, ``LoopNode(record=...)``), so recording costs the loop no
DDS delivery.

With the global ``run_id`` set (``delayed-arm run`` sets it) it records only
the run's messages: those whose header.frame_id is the run id, and, as /clock
has no header, a /clock only if it is the next value of the run's clock
(0, then each previous one + the /clock period of the run's config, which it
then needs).  What it refuses is counted per topic, warned about, and stored
in ``delayed_arm_sim/run`` as ``refused`` (JSON topic -> messages).  What the
loop nodes hand it intra-process is the run's by construction: not checked.
"""

from __future__ import annotations

import json
import struct
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter

from delayed_arm_sim.bag import CONFIG_METADATA, RUN_METADATA, BagWriteError, BagWriter
from delayed_arm_sim.core.params import (
    SHARED,
    ParameterError,
    experiment_configs,
    parameter_text_tree,
    parameter_tree,
    read_text,
)
from delayed_arm_sim.interface import cdr
from delayed_arm_sim.ros import wire
from delayed_arm_sim.ros.executor import steady_timer
from delayed_arm_sim.interface.topics import (
    CLOCK,
    DELAYED_TOPICS,
    DIAGNOSTICS,
    EFFORT_COMMAND,
    JOINT_STATES,
    LOOP_TOPICS,
    NOT_THIS_RUN,
    RUN_END,
)
from delayed_arm_sim.ros.loop_node import PLANT
from delayed_arm_sim.ros.qos import loop_qos, run_end_qos
from delayed_arm_sim.ros.main import run_node
from delayed_arm_sim.ros.parameters import declare_and_check

#: What it can record: the loop topics and the relays' delayed copies (issue 11).
_KNOWN = {**LOOP_TOPICS, **DELAYED_TOPICS}

#: Types whose CDR body starts with a builtin_interfaces/Time (own or header's).
STAMPED_TYPES = frozenset({
    "rosgraph_msgs/msg/Clock",
    "sensor_msgs/msg/JointState",
    "trajectory_msgs/msg/JointTrajectory",
    "std_msgs/msg/Header",
    "builtin_interfaces/msg/Time",
})

#: ``stop_after_steps``: how often (wall s) the counts are checked, and how long
#: (wall s) without a message, once both lockstep topics are complete, means
#: that the rest (/clock, /reference, the last diagnostics) is in too.
STOP_POLL = 0.05
STOP_GRACE = 0.25
#: Wall seconds without a message or an announcement, after the plant's end,
#: that mean that what is still missing will not come (a recorder started late):
#: over two of Fast DDS's ~3 s heartbeats, on which a lost sample is repaired.
END_GRACE = 7.0

#: Why a /clock is refused when the recorder has a run id.
OFF_THE_CLOCK = "not the next tick of this run's /clock"

def cdr_stamp_ns(data: bytes, type_name: str | None = None) -> int:
    """The builtin_interfaces/Time a loop message opens with (``cdr.stamp_ns``;
    another encapsulation through rclpy, given the type).  Negative times, and
    a buffer that cannot be read, give 0 (MCAP times are unsigned; the message
    is kept).
    """
    try:
        t_ns = cdr.stamp_ns(data)
        if t_ns is None and type_name is not None:
            t_ns = wire.stamp_ns(data, type_name)
    except (struct.error, ValueError, AttributeError):
        t_ns = None
    return t_ns if t_ns is not None and t_ns > 0 else 0


class Recorder(Node):
    """Records the loop topics into a bag; ``close()`` finishes it."""

    NODE_NAME = "recorder"
    #: What `run_node` reports in one line: a bag that cannot be written or finished.
    ERRORS = (BagWriteError,)

    def __init__(self, output: str | None = None, topics=None, config_text: str | None = None,
                 config_file: str | None = None, tap=None, intra_process: bool = False,
                 shown_as: str | None = None, **kwargs):
        # tap(topic, data, t_ns): also given every recorded message (the live viewer);
        # shown_as: the path the log lines name (a run's --out, not its staging directory)
        self._tap = tap
        self._shown_as = shown_as
        self._intra_process = intra_process
        overrides = list(kwargs.pop("parameter_overrides", []))
        given = {"output": output, "topics": topics, "config_text": config_text,
                 "config_file": config_file}
        overrides += [Parameter(k, value=list(v) if k == "topics" else str(v))
                      for k, v in given.items() if v is not None]
        super().__init__(self.NODE_NAME, parameter_overrides=overrides,
                         automatically_declare_parameters_from_overrides=True, **kwargs)
        self.done = False           # run_node's stop condition: set when recording failed
        self.exit_code = None
        self._lock = threading.Lock()
        self._writer: BagWriter | None = None
        self._final_counts: dict[str, int] | None = None
        try:
            self._start()
        except BaseException:
            self.close()
            super().destroy_node()
            raise

    def _start(self) -> None:
        c = declare_and_check(self, self.NODE_NAME)
        output, config_file, config_text, stop_after = (
            c.output, c.config_file, c.config_text, c.stop_after_steps)
        topics = c.topics or list(LOOP_TOPICS)
        self.run_id = c.run_id
        if not output:
            raise ParameterError("parameter 'output' (bag directory) is required")
        unknown = [t for t in topics if t not in _KNOWN]
        if unknown:
            raise ParameterError(f"parameter 'topics': {unknown[0]} is not a loop topic "
                                 f"({', '.join(_KNOWN)})")
        unstamped = [t for t in topics if _KNOWN[t] not in STAMPED_TYPES]
        if unstamped:            # a contract change: topics.py names a type without stamp
            raise ParameterError(f"parameter 'topics': {unstamped[0]} has type "
                                 f"{_KNOWN[unstamped[0]]}, which carries no stamp")
        if config_file and config_text:
            raise ParameterError("parameters 'config_file' and 'config_text' exclude each other")
        if config_file:
            config_text = read_text(config_file, "config_file")
        self._refused: dict[str, int] = {}
        source = "config_file" if config_file else "config_text"
        # the run's parameters, when the run id or the stop count needs them
        tree = (parameter_text_tree(config_text, f"parameter '{source}'") if config_text and
                (self.run_id or stop_after) else parameter_tree())
        plant, _, controller = self._run_configs(tree, source, config_text)
        self._clock_period = plant.clock_period_ns
        self._next_clock = 0

        try:
            self._writer = BagWriter(output, background=True)   # compression off the callback
        except BagWriteError as err:
            raise ParameterError(f"parameter 'output': {err}") from None
        self.output = self._shown_as or self._writer.path
        self._first_wall: float | None = None
        self._last_wall: float | None = None
        self._failure: str | None = None
        qos = loop_qos()
        for topic in dict.fromkeys(topics):
            self._writer.add_topic(topic, _KNOWN[topic], qos=qos)
        if config_text:
            self._writer.add_metadata(CONFIG_METADATA,
                                      {"path": config_file or "", "text": config_text})
        self._callbacks = {topic: self._callback(topic) for topic in dict.fromkeys(topics)}
        if not self._intra_process:
            for topic, callback in self._callbacks.items():
                self.create_subscription(wire.message_class(_KNOWN[topic]), topic, callback,
                                         qos, raw=True)
        self._stop_after = stop_after
        self._stop_counts = self._lockstep_counts(plant, controller, stop_after)
        self._announced: dict[str, int] = {}    # topic -> messages its node says it sent
        self._plant_end = None                  # the plant's /run_end message
        self._news_at = time.monotonic()        # last announcement
        until = f"the run's end on {RUN_END}"
        if stop_after:
            self._stop_timer = steady_timer(self, STOP_POLL, self._check_stop)
            until = f"{stop_after} steps"
        elif not self._intra_process:
            self.create_subscription(DiagnosticStatus, RUN_END, self._on_run_end, run_end_qos())
            self._stop_timer = steady_timer(self, STOP_POLL, self._check_end)
        self.get_logger().info(
            f"ready; recording {len(self._callbacks)} topics to {self.output}"
            f"{' (intra-process)' if self._intra_process else f' until {until}'}")

    def _run_configs(self, tree: dict, source: str, config_text: str):
        """The plant's, the reference's and the controller's configs of the run
        (its /clock period, its rates); with a run id, the config must name it."""
        if self.run_id and not config_text:
            raise ParameterError("parameter 'run_id': needs the run's config_file or "
                                 "config_text (its /clock period)")
        try:
            configs = experiment_configs(tree)
        except ParameterError as exc:
            raise ParameterError(f"parameter '{source}': {exc}") from None
        if self.run_id and tree[SHARED]["run_id"] != self.run_id:
            raise ParameterError(f"parameter 'run_id': {self.run_id!r} is not the run of "
                                 f"{source} (/**.run_id {tree[SHARED]['run_id']!r})")
        return configs

    def _run_filter(self, topic: str):
        """``accept(data)`` of a recorder with a run id (None without one)."""
        if not self.run_id:
            return None
        if topic == CLOCK:
            return self._next_tick
        prefix = cdr.frame_id_cdr(self.run_id)
        run_id, type_name, cdr_le = self.run_id, _KNOWN[topic], cdr.CDR_LE[:2]

        def carries_run_id(data) -> bool:
            # CDR_LE: the frame_id's bytes after the stamp, compared in place
            if data.startswith(cdr_le) and data.startswith(prefix, 12):
                return True
            try:                                                    # any other encoding
                return wire.frame_id(data, type_name) == run_id
            except wire.MalformedMessage:
                return False

        return carries_run_id

    def _next_tick(self, data) -> bool:
        """A /clock that is the run's next: 0, then each previous + the period."""
        try:
            t_ns = wire.clock(data)
        except wire.MalformedMessage:
            return False
        if t_ns != self._next_clock:
            return False
        self._next_clock += self._clock_period
        return True

    def _refuse(self, topic: str) -> None:
        with self._lock:
            n = self._refused[topic] = self._refused.get(topic, 0) + 1
        reason = OFF_THE_CLOCK if topic == CLOCK else NOT_THIS_RUN
        self.get_logger().warn(f"refused {topic} ({reason}); {n} so far",
                               throttle_duration_sec=1.0)

    def refused(self) -> dict[str, int]:
        """Messages refused so far as not this run's, per topic (run_id set)."""
        with self._lock:
            return dict(self._refused)

    def _check_stop(self) -> None:
        """``stop_after_steps``: once both lockstep topics hold that many messages
        and nothing more has come for STOP_GRACE, close."""
        if self.done:
            return
        counts = self.counts()
        if (all(counts.get(topic, 0) >= n for topic, n in self._stop_counts.items())
                and self.idle_for(STOP_GRACE)):
            self.close("; complete")
            self.exit_code = 0
            self.done = True

    def _on_run_end(self, status) -> None:
        """An end on /run_end of this run: the counts its node announces."""
        if status.hardware_id != self.run_id:
            return
        for kv in status.values:
            if kv.key in self._callbacks and kv.value.isdigit():
                self._announced[kv.key] = int(kv.value)
        if status.name == PLANT:
            self._plant_end = status
        self._news_at = time.monotonic()

    def _check_end(self) -> None:
        """After the plant's end: close once every recorded topic holds what its
        node announced; or, when nothing more has come for ``END_GRACE``, close
        and say what is missing (exit 1)."""
        if self.done or self._plant_end is None:
            return
        counts, announced = self.counts(), self._announced
        missing = [(counts.get(t, 0), announced.get(t), t) for t in self._callbacks
                   if announced.get(t) is None or counts.get(t, 0) < announced[t]]
        if missing and not (self.idle_for(END_GRACE)
                            and time.monotonic() - self._news_at >= END_GRACE):
            return
        self.close("; complete" if not missing else "")
        if missing:
            self.get_logger().error("missed " + ", ".join(
                f"{n - got} of {n} {t}" if n is not None else f"{t} (no end announced for it)"
                for got, n, t in missing))
        self.exit_code = 1 if missing else 0
        self.done = True

    def _lockstep_counts(self, plant, controller, steps: int) -> dict[str, int]:
        """What a lockstep loop of ``steps`` steps sends on each recorded topic
        (the run's parameters fix /clock's and the diagnostics' rates), so that
        ``stop_after_steps`` waits for all of it, not only for the two lockstep
        topics."""
        counts = {JOINT_STATES: steps, EFFORT_COMMAND: steps,
                  CLOCK: -(-steps // plant.clock_every),
                  DIAGNOSTICS: -(-steps // controller.diagnostics_every)}
        return {t: n for t, n in counts.items() if t in self._callbacks} if steps else {}

    def idle_for(self, seconds: float) -> bool:
        """Whether no message has come for ``seconds`` (wall) or more."""
        last = self._last_wall
        return last is None or time.monotonic() - last >= seconds

    def _callback(self, topic: str):
        """A lean per-topic callback: parse the stamp, append the bytes."""
        lock, write, clock, stamp = self._lock, self._writer.write, time.monotonic, cdr_stamp_ns
        tap = self._tap
        type_name = _KNOWN[topic]
        accept = None if self._intra_process else self._run_filter(topic)
        refuse = self._refuse

        def record(data: bytes) -> None:
            if accept is not None and not accept(data):
                return refuse(topic)
            t_ns = stamp(data, type_name)
            with lock:
                if self._writer is None:
                    return
                now = clock()
                if self._first_wall is None:
                    self._first_wall = now
                self._last_wall = now
                try:
                    write(topic, data, t_ns)
                except OSError as err:
                    self._fail(err)
            if tap is not None:
                tap(topic, data, t_ns)

        return record

    def _fail(self, err: OSError) -> None:
        self._failure = f"recording to {self.output} failed: {err.strerror or err}"
        self.get_logger().error(self._failure)
        writer, self._writer = self._writer, None
        self._final_counts = writer.counts()
        try:
            writer.close()               # keep what can be kept
        except OSError:
            pass
        self.exit_code = 1
        self.done = True

    # --- public ------------------------------------------------------------------

    def callback_for(self, topic: str):
        """What a publisher of ``topic`` in this process calls with each message
        it publishes (``intra_process``); None for a topic not recorded."""
        return self._callbacks.get(topic)

    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        with self._lock:
            if self._writer is None:
                return dict(self._final_counts or {})
            return self._writer.counts()

    @property
    def message_count(self) -> int:
        return sum(self.counts().values())

    @property
    def failure(self) -> str | None:
        """The one-line reason recording stopped early, if it did."""
        return self._failure

    def wall_time(self) -> float:
        """Wall seconds between the first and the last recorded message."""
        if self._first_wall is None:
            return 0.0
        return self._last_wall - self._first_wall

    def close(self, note: str = "") -> None:
        """Finish the bag (MCAP summary, run metadata, metadata.yaml); idempotent.
        ``note`` ends the line it logs.

        Raises ``BagWriteError`` (an OSError, one line) if the file cannot be finished.
        """
        with self._lock:
            writer, self._writer = self._writer, None
            if writer is None:
                return
            counts = writer.counts()
            self._final_counts = counts
            run = {"wall_time": repr(self.wall_time()), "counts": json.dumps(counts)}
            if self.run_id:
                run["refused"] = json.dumps(dict(sorted(self._refused.items())))
            if getattr(self, "_announced", None):
                run["announced"] = json.dumps(self._announced)
            writer.add_metadata(RUN_METADATA, run)
            writer.close()
        text = f"recorded {sum(counts.values())} messages to {self.output}{note}"
        if self.context.ok():
            self.get_logger().info(text)
        else:                                  # after a signal: no /rosout to log to
            print(f"{self.NODE_NAME}: {text}", file=sys.stderr)

    def destroy_node(self):
        try:
            self.close()
        except OSError as err:                 # a full disk: say so in one line
            self._failure = str(err)
            self.exit_code = 1
            print(f"{self.NODE_NAME}: error: {err}", file=sys.stderr)
        return super().destroy_node()


def main(args=None):
    return run_node(Recorder, args)


if __name__ == "__main__":
    sys.exit(main())
