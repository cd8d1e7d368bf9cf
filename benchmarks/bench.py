"""``delayed-arm bench``: the loop's speed, as one JSON object on stdout.

Every figure is the median of ``--repeat`` measurements taken in this one
invocation, so comparisons between them are fair:

- ``pingpong_us``: the messaging floor, a JointState round trip (the loop's
  own CDR bytes, raw subscriptions, the project's executor) in one process
  and across two processes;
- ``lockstep``: the paper scenario recorded, in-process and ``--processes``:
  real-time factor (simulated s per wall s) and µs per step;
- ``headless``: the same run without messaging (the compiled loop), with
  its bag, and ``headless_no_bag`` without (``run --headless --no-bag``);
- ``start_s``: the start-up cost of the compiled cores, cold (an empty
  numba cache, ``NUMBA_CACHE_DIR`` pointed at a fresh directory) and warm
  (the cache that cold run left; median of at least 3): a node process
  (the plant executable, to its "[plant]: ready" line, its core compiled or
  loaded) and a whole ``run --headless --no-bag`` of 0.1 s;
- ``step_split_us``: per step, the plant core, the controller core (with the
  reference sample) and the rest of an in-process step (messaging, recording);
- ``step_over_pingpong``: the three-process step time over the cross-process
  round trip;
- ``lockstep_over_pingpong``: per mode (``in_process``, ``processes``), the
  median over the lockstep runs of µs per step over the µs per round trip of
  a ping-pong of the same kind taken just before that run (issue 9's targets,
  2.5 and 1.5, beside them);
- ``in_process_floor``: what the in-process figure is up against: the
  lockstep's messages (2.4 per step) with no work in the callbacks, in µs per
  step and over an in-process ping-pong taken just before it;
- ``processes_floor``: what the three-process figure is up against: a
  cross-process ping-pong with a third process that only takes both topics,
  over the bare one, and the three-process loop with no recorder at all, in
  µs per step and over a ping-pong taken just before it;
- ``cross_process_floor``: interleaved rounds of the minimal ping-pong
  (``floor.py``: plain rclpy, two processes), the package's ping-pong and the
  three-process lockstep (no recorder): wall and CPU µs (/proc, summed over
  the processes) per round trip or step, and per-round ratios (median,
  range) against their targets, with the 1-minute load before and after;
- ``headless_bag``: ``run --headless`` of 20 s with its bag over ``--no-bag``
  (real-time factors, pairs one right after the other);
- ``first_sweep``: a 20-point sweep of 2 s points into an empty numba cache,
  after the install's compile step, and warm (``sweep.first_sweep``);
- ``foxglove``: the in-process RTF served to one Foxglove client against
  without the server (``viewer/bench.py``);
- ``peak_rss_mib``: peak resident memory of a whole in-process run, short and
  five times longer (nothing may grow with run length).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PINGPONG_ROUNDS = 5000
WARMUP_ROUNDS = 200


def _median(values):
    return statistics.median(values) if values else None


# ---------------------------------------------------------------- ping-pong


def _pingpong_nodes(context, rounds, cpu_pids=()):
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from delayed_arm_sim.interface.cdr import JointStateEncoder
    from delayed_arm_sim.interface.topics import JOINT_NAMES
    from delayed_arm_sim.ros.qos import loop_qos

    class Pinger(Node):
        def __init__(self):
            super().__init__("bench_ping", context=context)
            self.pub = self.create_publisher(JointState, "/bench/ping", loop_qos())
            self.create_subscription(JointState, "/bench/pong", self.on_pong, loop_qos(),
                                     raw=True)
            self.enc = JointStateEncoder(JOINT_NAMES)
            self.left = rounds + WARMUP_ROUNDS
            self.t0 = None
            self.elapsed = None
            self.cpu = None

        def send(self):
            self.pub.publish(self.enc.encode(self.left, (1.0, 2.0), (3.0, 4.0), (5.0, 6.0)))

        def on_pong(self, data):
            self.left -= 1
            if self.left == rounds:
                self.t0, self.cpu = time.perf_counter(), _cpu(cpu_pids)
            if self.left == 0:
                self.elapsed = time.perf_counter() - self.t0
                self.cpu = _cpu(cpu_pids) - self.cpu
                return
            self.send()

    return Pinger()


class Echo:
    """Answers /bench/ping on /bench/pong with the same bytes (also a process)."""

    def __init__(self, context):
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from delayed_arm_sim.ros.qos import loop_qos
        self.node = Node("bench_echo", context=context)
        pub = self.node.create_publisher(JointState, "/bench/pong", loop_qos())
        self.node.create_subscription(JointState, "/bench/ping", pub.publish, loop_qos(),
                                      raw=True)


class Listener:
    """Takes /bench/ping and /bench/pong and does nothing with them: what the
    recorder's process costs the loop before it writes anything (a process)."""

    def __init__(self, context):
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from delayed_arm_sim.ros.qos import loop_qos
        self.node = Node("bench_listener", context=context)
        self.taken = 0

        def take(data):
            self.taken += 1

        for topic in ("/bench/ping", "/bench/pong"):
            self.node.create_subscription(JointState, topic, take, loop_qos(), raw=True)


def _spawn(role: str, domain_id: int):
    return subprocess.Popen([sys.executable, "-m", "benchmarks.bench", role],
                            env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)},
                            stdin=subprocess.DEVNULL)


def _cpu(pids) -> float:
    """CPU s (utime + stime, /proc) of this process and ``pids``."""
    from benchmarks.floor import cpu_s
    return cpu_s() + sum(cpu_s(pid) for pid in pids)


def pingpong(cross_process: bool, domain_id: int, rounds=PINGPONG_ROUNDS,
             listener: bool = False) -> float:
    """µs per round trip; ``listener``: with a third process taking both topics."""
    return pingpong_figures(cross_process, domain_id, rounds, listener)["us"]


def pingpong_figures(cross_process: bool, domain_id: int, rounds=PINGPONG_ROUNDS,
                     listener: bool = False) -> dict:
    """The package's ping-pong: wall µs per round trip, and the CPU µs per round
    of the processes taking part (/proc)."""
    import rclpy
    from rclpy.context import Context

    from delayed_arm_sim.ros.executor import make_executor, spin_until
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes, children = [], []
    readers = 2 if listener else 1
    try:
        if cross_process:
            children.append(_spawn("--echo", domain_id))
        else:
            nodes.append(Echo(context).node)
        if listener:
            children.append(_spawn("--listen", domain_id))
        pinger = _pingpong_nodes(context, rounds, [child.pid for child in children])
        nodes.append(pinger)
        executor = make_executor(nodes, context=context)
        # wait for both directions (and the listener) to be matched
        if not spin_until(executor, lambda: pinger.pub.get_subscription_count() >= readers
                          and pinger.count_publishers("/bench/pong") > 0
                          and pinger.count_subscribers("/bench/pong") >= readers,
                          timeout_sec=20):
            raise RuntimeError("ping-pong peers did not match")
        spin_until(executor, lambda: False, timeout_sec=0.3)
        pinger.send()
        deadline = time.monotonic() + 120
        while pinger.elapsed is None and time.monotonic() < deadline:
            left = pinger.left
            spin_until(executor, lambda: pinger.elapsed is not None, timeout_sec=2.0)
            if pinger.left == left and pinger.elapsed is None:
                pinger.send()         # the first ping can be lost before matching completes
        executor.shutdown()
        if pinger.elapsed is None:
            raise RuntimeError("ping-pong did not complete within 120 s")
        return {"us": pinger.elapsed / rounds * 1e6, "cpu_us": pinger.cpu / rounds * 1e6}
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for child in children:
            child.terminate()
            child.wait(10)


def _peer_main(role: str):
    import rclpy

    from delayed_arm_sim.ros.executor import make_executor, spin_until
    rclpy.init()
    peer = (Echo if role == "--echo" else Listener)(rclpy.get_default_context())
    executor = make_executor([peer.node])
    with contextlib.suppress(KeyboardInterrupt, Exception):
        spin_until(executor, lambda: False)
    rclpy.try_shutdown()


# ---------------------------------------------------------------- runs


def timed_run(duration: float, mode: str, out: Path, config: Path | None = None) -> dict:
    """One recorded run; its metrics (stdout of the run swallowed)."""
    from delayed_arm_sim.run.command import RunOptions, run
    options = RunOptions(config=config, duration=duration, out=out, processes=mode == "processes",
                         headless=mode.startswith("headless"), no_bag=mode == "headless_no_bag",
                         force=True, progress=False, report=mode != "headless_no_bag")
    with contextlib.redirect_stdout(io.StringIO()):
        code = run(options)
    if code != 0:
        raise RuntimeError(f"{mode} run failed with status {code}")
    return json.loads((out / "metrics.json").read_text())


SLIDING_MODE = Path(__file__).resolve().parents[1] / "examples" / "sliding_mode"


def plugin_law_ratio(tmp: Path, repeat: int):
    """RTF of ``run --headless --no-bag`` (20 s) of the example plug-in law
    (examples/sliding_mode, pip-installed) over the paper law's, median of
    pairs run back to back (None if the example is not installed)."""
    from delayed_arm_sim.core.law_interface import installed
    if "sliding_mode" not in installed():
        return None
    pairs = [timed_run(20.0, "headless_no_bag", tmp / "plugin", SLIDING_MODE / "params.yaml")
             ["real_time_factor"] / timed_run(20.0, "headless_no_bag", tmp / "paper")
             ["real_time_factor"] for _ in range(repeat)]
    return _median(pairs)


#: lockstep mode -> whether its ping-pong partner is cross-process.
PAIRED_PINGPONG = {"in_process": False, "processes": True}
#: issue 9's targets for ``lockstep_over_pingpong``.
LOCKSTEP_TARGETS = {"in_process": 2.5, "processes": 1.5}


def paired_runs(duration: float, mode: str, out: Path, domain_id: int, repeat: int):
    """``repeat`` recorded runs of ``mode``, each right after a ping-pong of the
    same kind (in one process, or across two): the runs' metrics, and per pair
    µs per step over µs per round trip.  On a shared, loaded machine the load
    changes over minutes; a ratio of two figures taken seconds apart keeps
    far less of it than one of two medians taken minutes apart."""
    runs, ratios = [], []
    for _ in range(repeat):
        round_trip = pingpong(PAIRED_PINGPONG[mode], domain_id)
        metrics = timed_run(duration, mode, out)
        runs.append(metrics)
        ratios.append(metrics["wall_time"] / metrics["steps"] * 1e6 / round_trip)
    return runs, ratios


def unrecorded_processes_step(duration: float, domain_id: int) -> float:
    """µs per step of the three-process loop with no recorder at all."""
    return three_process_step(duration, domain_id)["us"]


def three_process_step(duration: float, domain_id: int) -> dict:
    """The three-process lockstep with no recorder: the controller and the
    reference as their executables, the plant in this process.  Timed over
    the middle of the run (from 10 % to 90 % of its steps, so start and end
    drop out): wall µs per step, and CPU µs per step summed over the three
    processes (/proc)."""
    import rclpy
    from rclpy.context import Context

    from delayed_arm_sim.core.params import SHARED
    from delayed_arm_sim.run.output import parameter_file_text
    from delayed_arm_sim.run.processes import Child, environment_for_children, \
        find_executable
    from delayed_arm_sim.run.command import RunOptions, experiment_tree
    from delayed_arm_sim.nodes.plant_node import PlantNode
    from delayed_arm_sim.ros.executor import make_executor, spin_until

    tree = experiment_tree(RunOptions(duration=duration))
    for params in tree.values():
        params.pop("expected_recorders", None)
    tree[SHARED]["expected_recorders"] = 0
    env = environment_for_children({**os.environ, "ROS_DOMAIN_ID": str(domain_id)})
    with tempfile.TemporaryDirectory(prefix="bench-unrecorded-") as tmp:
        params_path = Path(tmp) / "params.yaml"
        params_path.write_text(parameter_file_text(tree))
        ros_args = ["--ros-args", "--params-file", str(params_path)]
        children = [Child(name, [find_executable(name, env), *ros_args], env, Path(tmp))
                    for name in ("controller", "reference")]
        pids = [child.proc.pid for child in children]
        context = Context()
        rclpy.init(args=ros_args, context=context, domain_id=domain_id)
        plant = None
        try:
            plant = PlantNode(context=context)
            executor = make_executor([plant], context=context)
            window = []
            for share in (0.1, 0.9):
                at = int(plant.total_steps * share)
                spin_until(executor, lambda: plant.done or plant.sim.k >= at, timeout_sec=300)
                window.append((plant.sim.k, time.perf_counter(), _cpu(pids)))
            spin_until(executor, lambda: plant.done, timeout_sec=300)
            executor.shutdown()
            if plant.exit_code != 0 or plant.finished_at is None:
                raise RuntimeError(f"unrecorded loop failed: {plant.error or 'timed out'}")
            (k0, t0, cpu0), (k1, t1, cpu1) = window
            return {"us": (t1 - t0) / (k1 - k0) * 1e6, "cpu_us": (cpu1 - cpu0) / (k1 - k0) * 1e6}
        finally:
            if plant is not None:
                plant.destroy_node()
            rclpy.try_shutdown(context=context)
            for child in children:
                child.stop()


def minimal_pingpong(domain_id: int, rounds: int = PINGPONG_ROUNDS) -> dict:
    """``benchmarks/floor.py``: the plain rclpy ping-pong, both sides processes."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
    echo = subprocess.Popen([sys.executable, "-m", "benchmarks.floor", "echo"], env=env,
                            stdin=subprocess.DEVNULL)
    try:
        done = subprocess.run([sys.executable, "-m", "benchmarks.floor", "ping", str(rounds),
                               str(echo.pid)], env=env, stdin=subprocess.DEVNULL,
                              capture_output=True, text=True, timeout=180, check=True)
        return json.loads(done.stdout.strip().splitlines()[-1])
    finally:
        echo.send_signal(signal.SIGINT)
        try:
            echo.wait(10)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait()


def _spread(values) -> dict:
    return {"median": _median(values), "range": [min(values), max(values)]}


def cross_process_floor(domain_id: int, rounds: int = 5, duration: float = 2.0) -> dict:
    """Issue 21's three ratios, from ``rounds`` interleaved rounds of: the
    minimal ping-pong, the package's ping-pong, the three-process lockstep
    (the round trip is bimodal here, two processes on one core or on two,
    so each ratio is per round, then median and range)."""
    figures = {"minimal": [], "package": [], "step": []}
    load = [os.getloadavg()[0]]
    for _ in range(rounds):
        figures["minimal"].append(minimal_pingpong(domain_id))
        figures["package"].append(pingpong_figures(True, domain_id))
        figures["step"].append(three_process_step(duration, domain_id))
    load.append(os.getloadavg()[0])

    def ratios(of, over, key):
        return _spread([a[key] / b[key] for a, b in zip(figures[of], figures[over])])

    return {
        "rounds": rounds, "load_1min": load,
        **{f"{name}_us": _spread([f["us"] for f in runs]) for name, runs in figures.items()},
        **{f"{name}_cpu_us": _spread([f["cpu_us"] for f in runs])
           for name, runs in figures.items()},
        "step_over_minimal": ratios("step", "minimal", "us"),
        "package_over_minimal": ratios("package", "minimal", "us"),
        "package_over_minimal_cpu": ratios("package", "minimal", "cpu_us"),
        "step_cpu_over_minimal_cpu": ratios("step", "minimal", "cpu_us"),
        "targets": {"step_over_minimal": 2.0, "package_over_minimal": 1.1,
                    "step_cpu_over_minimal_cpu": 3.0},
    }


def message_pattern_step(domain_id: int, rounds: int = PINGPONG_ROUNDS) -> float:
    """µs per step of the in-process lockstep's messages with no work in the
    callbacks: a /joint_states sample answered by a command, a /clock to a
    third node and a diagnostics message every fifth step (the paper's
    rates), the loop's own CDR bytes, one executor."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from adaptive_nn_controller.law import DIAGNOSTIC_LABELS
    from delayed_arm_sim.interface.cdr import ClockEncoder, JointStateEncoder
    from delayed_arm_sim.ros.executor import make_executor, spin_until
    from delayed_arm_sim.interface.topics import JOINT_NAMES
    from delayed_arm_sim.ros.qos import loop_qos

    every = 5
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes = [Node(name, context=context) for name in ("bench_plant", "bench_law", "bench_ref")]
    try:
        plant, law, ref = nodes
        qos = loop_qos()
        states = plant.create_publisher(JointState, "/bench/joint_states", qos)
        clock = plant.create_publisher(Clock, "/bench/clock", qos)
        effort = law.create_publisher(JointState, "/bench/effort_command", qos)
        diagnostics = law.create_publisher(JointState, "/bench/diagnostics", qos)
        state_cdr, clock_cdr = JointStateEncoder(JOINT_NAMES), ClockEncoder()
        effort_cdr = JointStateEncoder(JOINT_NAMES, position=False, velocity=False)
        diag_cdr = JointStateEncoder(DIAGNOSTIC_LABELS, velocity=False, effort=False)
        zeros = [0.0] * len(DIAGNOSTIC_LABELS)
        k = [0]
        timing = {}

        def sample():
            if k[0] % every == 0:
                clock.publish(clock_cdr.encode(k[0]))
            states.publish(state_cdr.encode(k[0], (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))

        def on_state(data):
            effort.publish(effort_cdr.encode(k[0], effort=(0.0, 0.0)))
            if k[0] % every == 0:
                diagnostics.publish(diag_cdr.encode(k[0], zeros))

        def on_effort(data):
            k[0] += 1
            if k[0] == WARMUP_ROUNDS:
                timing["t0"] = time.perf_counter()
            elif k[0] == WARMUP_ROUNDS + rounds:
                timing["t1"] = time.perf_counter()
                return
            sample()

        law.create_subscription(JointState, "/bench/joint_states", on_state, qos, raw=True)
        plant.create_subscription(JointState, "/bench/effort_command", on_effort, qos, raw=True)
        ref.create_subscription(Clock, "/bench/clock", lambda data: None, qos, raw=True)
        executor = make_executor(nodes, context=context)
        if not spin_until(executor, lambda: min(p.get_subscription_count()
                                                for p in (states, clock, effort)) > 0,
                          timeout_sec=20):
            raise RuntimeError("message-pattern nodes did not match")
        sample()
        done = spin_until(executor, lambda: "t1" in timing, timeout_sec=120)
        executor.shutdown()
        if not done:
            raise RuntimeError("message pattern did not complete within 120 s")
        return (timing["t1"] - timing["t0"]) / rounds * 1e6
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def headless_bag_ratio(duration: float, repeat: int, tmp: Path) -> dict:
    """``run --headless`` with its full bag over ``--no-bag`` (real-time factors,
    each pair taken one right after the other, ``repeat`` pairs: median, range)."""
    pairs = [(timed_run(duration, "headless", tmp / "ratio_bag")["real_time_factor"],
              timed_run(duration, "headless_no_bag", tmp / "ratio_no_bag")["real_time_factor"])
             for _ in range(repeat)]
    return {"duration_s": duration, "bag_rtf": _spread([b for b, _ in pairs]),
            "no_bag_rtf": _spread([n for _, n in pairs]),
            "bag_over_no_bag": _spread([b / n for b, n in pairs]), "target": 0.3}


def in_process_floor(domain_id: int, repeat: int) -> dict:
    """What the in-process figure is up against: the lockstep's messages with
    no work (``message_pattern_step``), over an in-process ping-pong taken just
    before it (medians)."""
    steps, ratios = [], []
    for _ in range(repeat):
        bare = pingpong(False, domain_id)
        step = message_pattern_step(domain_id)
        steps.append(step)
        ratios.append(step / bare)
    return {"message_pattern_us_per_step": _median(steps),
            "message_pattern_over_pingpong": _median(ratios)}


def processes_floor(duration: float, domain_id: int, repeat: int) -> dict:
    """What the three-process target is up against, each ratio paired with a
    cross-process ping-pong taken just before it (medians): a third process
    that only takes both ping-pong topics (what a recorder process costs
    before it writes a byte), and the loop with no recorder at all."""
    listener, unrecorded, steps = [], [], []
    for _ in range(repeat):
        bare = pingpong(True, domain_id)
        listener.append(pingpong(True, domain_id, listener=True) / bare)
        bare = pingpong(True, domain_id)
        step = unrecorded_processes_step(duration, domain_id)
        steps.append(step)
        unrecorded.append(step / bare)
    return {"pingpong_with_listener_over_pingpong": _median(listener),
            "unrecorded_us_per_step": _median(steps),
            "unrecorded_step_over_pingpong": _median(unrecorded)}


def step_split(duration: float) -> dict:
    """µs per step of the plant core and of the controller core (+ reference)."""
    from delayed_arm_sim.core.law_interface import Controller
    from delayed_arm_sim.core.params import experiment_configs, parameter_tree
    from delayed_arm_sim.core.simulator import PlantSimulator
    from reference_gen.reference import ReferenceTrajectory
    plant_cfg, ref_cfg, ctl_cfg = experiment_configs(parameter_tree())
    plant, ref, law = (PlantSimulator(plant_cfg), ReferenceTrajectory(ref_cfg),
                       Controller(ctl_cfg))
    steps = round(duration / plant.period)
    clock = time.perf_counter
    t_plant = t_ctl = 0.0
    for k in range(steps):
        t0 = clock()
        q1, q2, v1, v2 = plant.state
        y, yd, _ = ref.at_step(k)
        u, _ = law.step(k * plant.period, (q1, q2), (v1, v2), y, yd)
        t1 = clock()
        plant.step(*u)
        t2 = clock()
        t_ctl += t1 - t0
        t_plant += t2 - t1
    return {"plant": t_plant / steps * 1e6, "controller": t_ctl / steps * 1e6}


def _node_ready_s(executable: Path, env: dict, word: str, timeout: float = 300.0) -> float:
    """Wall s from starting a node executable to its ``word`` log line (then stopped)."""
    import select
    import signal
    started = time.monotonic()
    proc = subprocess.Popen([str(executable)], env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        buffer = b""
        while word.encode() not in buffer:
            left = started + timeout - time.monotonic()
            if left <= 0 or proc.poll() is not None:
                raise RuntimeError(f"{executable.name} did not say {word!r}")
            ready, _, _ = select.select([proc.stdout], [], [], min(left, 1.0))
            if ready:
                buffer += os.read(proc.stdout.fileno(), 65536)
        return time.monotonic() - started
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _process_s(argv, env: dict) -> float:
    started = time.monotonic()
    subprocess.run(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=True, timeout=600)
    return time.monotonic() - started


def start_times(tmp: Path, repeat: int = 3) -> dict:
    """Cold (empty cache) and warm start (median of ``repeat``) of the plant node
    and of a short ``run --headless --no-bag``, s."""
    plant = Path(sys.prefix) / "lib" / "delayed_arm_sim" / "plant"
    figures = {}
    for name in ("node_plant", "run_headless_no_bag"):
        cache = tempfile.mkdtemp(prefix="numba-cache-", dir=tmp)
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        if name == "node_plant":
            if not plant.exists():
                continue
            measure = lambda: _node_ready_s(plant, env, "[plant]: ready")  # noqa: E731
        else:
            argv = [sys.executable, "-m", "delayed_arm_sim.cli", "run", "--headless",
                    "--no-bag", "--no-report", "--no-progress", "--duration", "0.1",
                    "--force", "--out", str(tmp / "start_run")]
            measure = lambda: _process_s(argv, env)  # noqa: E731
        cold = measure()
        figures[name] = {"cold": cold, "warm": _median([measure() for _ in range(repeat)])}
    return figures


def _vm_hwm_kib(pid: int) -> int | None:
    """The process's peak resident set (VmHWM) so far, KiB."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


def peak_rss_mib(duration: float, out: Path) -> float:
    """Peak RSS of an in-process run (the loop and its recording; no report,
    which holds the whole recording in memory by design) in a child process.

    Read from the child's own VmHWM while it runs: ``ru_maxrss`` of a child
    starts from the RSS of the parent it was forked from (here the bench
    itself), which would hide the child's own peak.
    """
    argv = [sys.executable, "-m", "delayed_arm_sim.cli", "run", "--duration", str(duration),
            "--out", str(out), "--force", "--no-progress", "--no-report"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak = 0
    while proc.poll() is None:
        peak = max(peak, _vm_hwm_kib(proc.pid) or 0)
        time.sleep(0.1)
    if proc.returncode != 0:
        raise RuntimeError(f"memory run of {duration} s failed")
    return peak / 1024.0


def targets(domain_id: int, repeat: int, duration: float, tmp: Path, quick: bool = False,
            only=None) -> dict:
    """The figures the three-process, headless-bag and first-sweep targets are
    read from (``only``: one of them)."""
    figures = {}
    if only in (None, "floor"):
        figures["cross_process_floor"] = cross_process_floor(
            domain_id, max(repeat, 1 if quick else 5), duration)
    if only in (None, "headless"):
        figures["headless_bag"] = headless_bag_ratio(duration if quick else 20.0,
                                                     max(repeat, 1 if quick else 3), tmp)
    if only in (None, "sweep") and not quick:
        from benchmarks.sweep import first_sweep
        figures["first_sweep"] = first_sweep(max(1, repeat // 2))
    return figures


def bench(repeat: int = 3, duration: float = 2.0, memory_durations=(20.0, 100.0),
          quick: bool = False) -> dict:
    from delayed_arm_sim.ros.isolation import claim_domain_id
    result = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "platform": platform.platform()},
              "repeat": repeat, "lockstep_duration_s": duration,
              "executor": "rclpy.experimental.EventsExecutor"}
    with claim_domain_id() as claim, tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        tmp = Path(tmp)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["ROS_DOMAIN_ID"] = str(claim.domain_id)
        result["pingpong_us"] = {
            "in_process": _median([pingpong(False, claim.domain_id) for _ in range(repeat)]),
            "cross_process": _median([pingpong(True, claim.domain_id) for _ in range(repeat)]),
        }
        lockstep, paired = {}, {}
        for mode in ("in_process", "processes", "headless", "headless_no_bag"):
            if mode in PAIRED_PINGPONG:
                runs, ratios = paired_runs(duration, mode, tmp / mode, claim.domain_id, repeat)
                paired[mode] = _median(ratios)
            else:
                runs = [timed_run(duration, mode, tmp / mode) for _ in range(repeat)]
            wall = _median([r["wall_time"] for r in runs])
            steps = runs[0]["steps"]
            lockstep[mode] = {"real_time_factor": _median([r["real_time_factor"] for r in runs]),
                              "us_per_step": wall / steps * 1e6, "steps": steps}
        result["headless"] = lockstep.pop("headless")
        result["headless_no_bag"] = lockstep.pop("headless_no_bag")
        paper = timed_run(20.0, "headless_no_bag", tmp / "paper_no_bag")
        result["headless_no_bag_paper_20s"] = {
            "real_time_factor": paper["real_time_factor"],
            "us_per_step": paper["wall_time"] / paper["steps"] * 1e6, "steps": paper["steps"]}
        result["ratios"] = {"plugin_law_over_paper_no_bag": plugin_law_ratio(tmp, repeat)}
        result["start_s"] = start_times(tmp, max(repeat, 3))
        result["lockstep"] = lockstep
        split = [step_split(duration) for _ in range(repeat)]
        plant = _median([s["plant"] for s in split])
        ctl = _median([s["controller"] for s in split])
        in_step = lockstep["in_process"]["us_per_step"]
        result["step_split_us"] = {"plant_core": plant, "controller_core": ctl,
                                   "messaging_and_recording": in_step - plant - ctl,
                                   "in_process_step": in_step}
        result["step_over_pingpong"] = (lockstep["processes"]["us_per_step"]
                                        / result["pingpong_us"]["cross_process"])
        result["lockstep_over_pingpong"] = {**paired, "targets": dict(LOCKSTEP_TARGETS)}
        result["in_process_floor"] = in_process_floor(claim.domain_id, repeat)
        result["processes_floor"] = processes_floor(duration, claim.domain_id, repeat)
        result.update(targets(claim.domain_id, repeat, duration, tmp, quick))
        from benchmarks.viewer import foxglove_cost
        result["foxglove"] = foxglove_cost(duration, repeat, tmp)
        if memory_durations:
            short, long = memory_durations
            rss = {f"{short:g}s": peak_rss_mib(short, tmp / "mem_short"),
                   f"{long:g}s": peak_rss_mib(long, tmp / "mem_long")}
            rss["ratio"] = rss[f"{long:g}s"] / rss[f"{short:g}s"]
            result["peak_rss_mib"] = rss
    return result


@contextlib.contextmanager
def _stdout_for_figures_only():
    """While the bench runs, file descriptor 1 goes to stderr (Fast DDS and the
    child processes may log to stdout); yields the real stdout, for the JSON."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        with os.fdopen(os.dup(saved), "w") as real:
            yield real
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def main_from_args(args) -> int:
    with _stdout_for_figures_only() as stdout:
        if args.only:
            from delayed_arm_sim.ros.isolation import claim_domain_id
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
            with claim_domain_id() as claim, tempfile.TemporaryDirectory(prefix="bench-") as tmp:
                os.environ["ROS_DOMAIN_ID"] = str(claim.domain_id)
                figures = {"machine": {"python": platform.python_version(),
                                       "cpus": os.cpu_count()},
                           **targets(claim.domain_id, args.repeat, args.duration, Path(tmp),
                                     only=args.only)}
        elif getattr(args, "sweep", False):
            from benchmarks.sweep import sweep_bench
            figures = {"machine": {"python": platform.python_version(),
                                   "cpus": os.cpu_count()},
                       "sweep": sweep_bench(1.0, 2) if args.quick else sweep_bench()}
        else:
            memory = (tuple(args.memory) if args.memory
                      else (4.0, 20.0) if args.quick else (20.0, 100.0))
            repeat = 1 if args.quick else args.repeat
            duration = min(args.duration, 1.0) if args.quick else args.duration
            figures = bench(repeat, duration, memory, args.quick)
        print(json.dumps(figures, indent=2), file=stdout)
    return 0


def main(argv=None) -> int:
    import argparse

    from delayed_arm_sim.arguments import positive_float, positive_int

    p = argparse.ArgumentParser(prog="python -m benchmarks.bench",
                                description="measure the loop's speed; prints one JSON object")
    p.add_argument("--repeat", type=positive_int, default=3,
                   help="runs per figure (median reported)")
    p.add_argument("--duration", type=positive_float, default=2.0,
                   help="simulated seconds per lockstep run (default 2)")
    p.add_argument("--quick", action="store_true", help="fewer, shorter measurements")
    p.add_argument("--memory", nargs=2, type=positive_float, metavar=("SHORT", "LONG"),
                   help="simulated s of the two memory runs (default 20 100; --quick: 4 20)")
    p.add_argument("--sweep", action="store_true",
                   help="only the sweep figures: throughput with 1 and 2 Dask workers, "
                        "overhead per point")
    p.add_argument("--only", choices=("floor", "headless", "sweep"),
                   help="only the figures of one target: the three-process loop against "
                        "the minimal ping-pong (--repeat rounds, at least 5), the headless "
                        "bag, the first sweep after an install")
    return main_from_args(p.parse_args(argv))


if __name__ == "__main__":
    if sys.argv[1:] in (["--echo"], ["--listen"]):
        _peer_main(sys.argv[1])
    else:
        raise SystemExit(main())
