"""The floor under the three-process loop: a minimal cross-process ping-pong.

Plain rclpy, nothing of the package: two processes, an EventsExecutor each,
raw bytes of a 2-joint ``sensor_msgs/JointState``; the echo publishes every
ping back as it came, the pinging side publishes and calls ``spin_once`` until
the pong is there (both spin with ``spin_once``).  ``python -m benchmarks.floor echo`` and ``python -m
benchmarks.floor ping ROUNDS ECHO_PID`` are the two sides; the pinging side
prints one JSON line: wall µs per round trip and the CPU µs per round of both
processes (utime + stime from /proc, so it does not matter whether the two
shared a core or not).
"""

from __future__ import annotations

import json
import os
import sys
import time

WARMUP = 200
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int | str = "self") -> float:
    """utime + stime of a process (all its threads) from /proc, s."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def echo() -> None:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("floor_echo")
    pong = node.create_publisher(JointState, "/floor/pong", 10)
    node.create_subscription(JointState, "/floor/ping", pong.publish, 10, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while True:                # (EventsExecutor.spin() of rclpy 7.1 dispatched nothing here)
            executor.spin_once(timeout_sec=1.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def ping(rounds: int, echo_pid: int) -> dict:
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("floor_ping")
    ping = node.create_publisher(JointState, "/floor/ping", 10)
    pongs = [0]
    node.create_subscription(JointState, "/floor/pong",
                             lambda data: pongs.__setitem__(0, pongs[0] + 1), 10, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 30
    while ping.get_subscription_count() == 0 or node.count_publishers("/floor/pong") == 0:
        if time.monotonic() > deadline:
            raise SystemExit("floor: the echo did not match within 30 s")
        executor.spin_once(timeout_sec=0.1)
    data = serialize_message(JointState(name=["joint1", "joint2"], position=[0.1, 0.2],
                                        velocity=[0.3, 0.4], effort=[0.5, 0.6]))
    while pongs[0] < 1:                      # the first ping may go before the match is complete
        ping.publish(data)
        executor.spin_once(timeout_sec=0.5)
    end = time.monotonic() + 0.3             # late pongs of those extra pings
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    pongs[0] = 0
    for i in range(WARMUP + rounds):
        if i == WARMUP:
            t0, cpu0, echo0 = time.perf_counter(), cpu_s(), cpu_s(echo_pid)
        ping.publish(data)
        while pongs[0] <= i:
            executor.spin_once(timeout_sec=1.0)
    wall, cpu, echo_cpu = time.perf_counter() - t0, cpu_s() - cpu0, cpu_s(echo_pid) - echo0
    return {"us": wall / rounds * 1e6, "cpu_us": (cpu + echo_cpu) / rounds * 1e6}


if __name__ == "__main__":
    if sys.argv[1] == "echo":
        echo()
    else:
        print(json.dumps(ping(int(sys.argv[2]), int(sys.argv[3]))), flush=True)
