"""The Foxglove live server: the loop topics and the viewing topics, off the loop.

``LiveView`` serves the Foxglove WebSocket protocol (``foxglove-sdk``, bound to
127.0.0.1) with one channel per loop topic (schema encoding ``ros2msg``, the
bag's full definitions; message encoding ``cdr``: the loop's own bytes) and the
viewing topics of ``scene``.

What the loop does for it is ``tap(topic, data, t_ns)`` per message: keep the
bytes as that topic's latest (one assignment) and, only while a client is
subscribed to that loop topic, append them to a bounded queue that drops its
oldest entry when full.  A thread of its own, ``RATE_HZ`` times a wall second,
drains that queue into the server and builds the viewing topics from the
latest messages.  The viewer never changes what the loop computes, and the
loop never waits for it, except to be paced: with ``rate`` > 0, ``tap`` holds
each /joint_states until its stamp's wall time over ``rate`` (lockstep: the
whole loop runs at that pace, exactly).
"""

from __future__ import annotations

import collections
import sys
import threading
import time

import foxglove
from foxglove import Channel, Schema
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

from delayed_arm_sim.bag.msgdefs import DefinitionError, full_definition
from delayed_arm_sim.interface.topics import JOINT_STATES, LOOP_TOPICS
from delayed_arm_sim.viewer import DEFAULT_PORT, ViewerError, scene

HOST = "127.0.0.1"
#: Viewing topics per wall second (a viewer wants 50–100 Hz).
RATE_HZ = 60.0
#: Loop messages queued for subscribed clients before the oldest is dropped
#: (~0.4 s of the 5 kHz /joint_states).
QUEUE_DEPTH = 2048
#: Messages the server holds per client that reads slower than they come
#: (~4 s of /joint_states; the SDK's default, 1024, drops a start-up transient).
BACKLOG = 20_000


class _Subscriptions:
    """``foxglove.websocket.ServerListener``: which topics have a client, and
which clients have subscribed."""

    def __init__(self):
        self.counts = collections.Counter()
        self.topics = frozenset()          # replaced whole: read without a lock
        self.clients = set()

    def on_subscribe(self, client, channel) -> None:
        self.clients.add(client.id)
        self.counts[channel.topic] += 1
        self.topics = frozenset(t for t, n in self.counts.items() if n > 0)

    def on_unsubscribe(self, client, channel) -> None:
        self.counts[channel.topic] -= 1
        self.topics = frozenset(t for t, n in self.counts.items() if n > 0)


def ros_schema(type_name: str) -> Schema:
    """A loop topic's schema as rosbag2 and Foxglove know it: ``ros2msg``."""
    return Schema(name=type_name, encoding="ros2msg",
                  data=full_definition(type_name).encode("utf-8"))


class LiveView:
    """A Foxglove server fed by ``tap``, paced at ``rate`` (0: not paced);
    ``close()`` stops it."""

    def __init__(self, ros_topics: dict, geometry: scene.ArmGeometry, port: int = DEFAULT_PORT,
                 rate: float = 0.0):
        self.geometry = geometry
        geometry.exogenous(0.0)      # the compiled signals loaded now, not in the first flush
        self._context = foxglove.Context()
        self._subscriptions = _Subscriptions()
        try:
            self._ros = {topic: Channel(topic, schema=ros_schema(type_name),
                                        message_encoding="cdr", context=self._context)
                         for topic, type_name in ros_topics.items()}
        except DefinitionError as exc:
            raise ViewerError(f"foxglove: {exc}") from None
        self._viewing = {
            scene.TF_TOPIC: FrameTransformsChannel(scene.TF_TOPIC, context=self._context),
            scene.SCENE_TOPIC: SceneUpdateChannel(scene.SCENE_TOPIC, context=self._context),
            scene.SERIES_TOPIC: Channel(scene.SERIES_TOPIC, schema=scene.SERIES_SCHEMA,
                                        context=self._context),
        }
        try:
            self.server = foxglove.start_server(
                name="delayed_arm_sim", host=HOST, port=int(port), context=self._context,
                server_listener=self._subscriptions, message_backlog_size=BACKLOG)
        except (RuntimeError, OverflowError, ValueError) as exc:
            reason = str(exc).split(": ", 1)[-1]
            raise ViewerError(f"--foxglove-port {port}: cannot serve on {HOST}:{port}: "
                              f"{reason}") from None
        self.port = self.server.port
        self.state = scene.ViewState(self.geometry)
        self._queue = collections.deque(maxlen=QUEUE_DEPTH)
        self._period = 1.0 / RATE_HZ
        self._stop = threading.Event()
        self._shown = None
        self._scale = 1.0 / (rate * 1e9) if rate else 0.0     # wall s per stamp ns
        self._origin = None
        self._thread = threading.Thread(target=self._feed, name="foxglove-view", daemon=True)
        self._thread.start()

    # --- the loop's side ------------------------------------------------------------

    def tap(self, topic: str, data: bytes, t_ns: int) -> None:
        """One loop message: remember it; queue it if a client subscribed to it."""
        self.state.update(topic, data, t_ns)
        if topic in self._subscriptions.topics:
            self._queue.append((topic, data, t_ns))
        if self._scale and topic == JOINT_STATES:
            now = time.monotonic()
            if self._origin is None:
                self._origin = now - t_ns * self._scale
            left = self._origin + t_ns * self._scale - now
            if left > 0:
                time.sleep(left)

    # --- the viewer's side ----------------------------------------------------------

    def announce(self) -> None:
        """Print where to connect (one line, on stderr)."""
        print(f"foxglove: serving on ws://{HOST}:{self.port} (Foxglove: Open connection > "
              f"Foxglove WebSocket)", file=sys.stderr, flush=True)

    def wait_for_clients(self, n: int, stop) -> bool:
        """Until ``n`` clients have subscribed to a channel; False if ``stop()`` first."""
        if n > 0:
            print(f"foxglove: waiting for {n} client{'s' * (n > 1)} to subscribe",
                  file=sys.stderr, flush=True)
        while len(self._subscriptions.clients) < n:
            if stop():
                return False
            time.sleep(0.05)
        return True

    def serve_until(self, stop) -> None:
        """After the run: go on serving until ``stop()`` (Ctrl-C), saying so."""
        print(f"foxglove: done; still serving on ws://{HOST}:{self.port} until Ctrl-C",
              file=sys.stderr, flush=True)
        while not stop():
            time.sleep(0.05)

    def flush(self) -> None:
        """Send what is queued and the viewing topics of the latest sample."""
        queue, channels = self._queue, self._ros
        while queue:
            try:
                topic, data, t_ns = queue.popleft()
            except IndexError:             # emptied by clear() meanwhile
                break
            channels[topic].log(data, log_time=t_ns)
        sample = self.state.sample()
        if sample is None or sample.t_ns == self._shown:
            return
        self._shown = sample.t_ns
        for topic, message in scene.viewing_messages(sample, self.geometry).items():
            self._viewing[topic].log(message, log_time=sample.t_ns)

    def clear(self) -> None:
        """Tell clients to drop what they hold (time restarts: ``play --loop``)."""
        self._queue.clear()
        self._shown = None
        self.server.clear_session()

    def _feed(self) -> None:
        while not self._stop.wait(self._period):
            try:
                self.flush()
            except Exception as exc:     # the viewer must never take the run down
                print(f"foxglove: viewer stopped: {exc}", file=sys.stderr)
                return

    def close(self) -> None:
        """Flush once more and stop the server; idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.flush()
        finally:
            self.server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_run_view(port: int, tree, processes: bool = False, rate: float = 0.0) -> LiveView:
    """``run --foxglove``: the loop topics' server, started before the run (a
    port in use ends the command before anything is written), its URL printed;
    ``rate`` paces an in-process run.

    In-process runs feed it from the recorder's callback, ``--processes`` runs
    from the parent's node (``processes._Watch``), which is one more
    subscriber of every loop topic: ``expected_recorders`` is raised by one
    in ``tree``, so that no publisher takes it for the recorder and starts
    without it.  ``--headless`` runs serve their bag afterwards
    (``bags.serve_recorded``).
    """
    from delayed_arm_sim.core.params import SHARED, experiment_configs
    if processes:
        tree[SHARED]["expected_recorders"] += 1
    view = LiveView(LOOP_TOPICS, scene.ArmGeometry.from_config(experiment_configs(tree)[0]),
                    port=port, rate=rate)
    view.announce()
    return view
