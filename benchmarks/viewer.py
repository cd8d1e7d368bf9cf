"""``bench``'s ``foxglove`` figure: the RTF of an in-process run served to one
Foxglove client, against the same run without the server, in one invocation.

The client is a separate process (``python -m benchmarks.viewer``,
the ``websockets`` package) that subscribes to what the shipped layout shows
(the ``/viewer/...`` topics) and reads until the server ends.  Runs alternate
(without, with, without, ...) so that load on the machine hits both alike.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import socket
import statistics
import subprocess
import sys
from pathlib import Path

CLIENT_TOPICS = ("/viewer/tf", "/viewer/scene", "/viewer/series")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(duration: float, out: Path, port: int | None) -> float:
    from delayed_arm_sim.run.command import RunOptions, run
    options = RunOptions(duration=duration, out=out, force=True, progress=False,
                         foxglove_port=port, serve_after=False,    # unpaced, then ends
                         rate=None if port is None else 0.0)
    with contextlib.redirect_stdout(io.StringIO()):
        code = run(options)
    if code != 0:
        raise RuntimeError(f"run with foxglove port {port} failed with status {code}")
    return json.loads((out / "metrics.json").read_text())["real_time_factor"]


def foxglove_cost(duration: float, repeat: int, tmp: Path) -> dict:
    """Medians {real_time_factor: {without, with_client}}, their ratio, every run's
    RTF (the machine's load shows there) and the client's message counts."""
    try:
        import websockets  # noqa: F401  (a test extra; the client needs it)
    except ImportError:
        return {"skipped": "the websockets package is not installed"}
    without, served, received = [], [], []
    for i in range(repeat):
        without.append(_run(duration, tmp / f"fox_without{i}", None))
        port = _free_port()
        client = subprocess.Popen([sys.executable, "-m", "benchmarks.viewer",
                                   str(port)], stdout=subprocess.PIPE, text=True)
        try:
            served.append(_run(duration, tmp / f"fox_with{i}", port))
            text, _ = client.communicate(timeout=30)
            received.append(int(text.strip() or 0))
        finally:
            if client.poll() is None:
                client.kill()
                client.wait()
    a, b = statistics.median(without), statistics.median(served)
    return {"real_time_factor": {"without": a, "with_client": b}, "ratio": b / a,
            "runs": {"without": without, "with_client": served},
            "client_topics": list(CLIENT_TOPICS), "messages_received": received}


async def _client(port: int) -> int:
    import time

    import websockets
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", compression=None,
                                          subprotocols=["foxglove.sdk.v1",
                                                        "foxglove.websocket.v1"],
                                          max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                return 0
            await asyncio.sleep(0.02)
    count, subscribed = 0, False
    try:
        async for frame in ws:
            if isinstance(frame, bytes):
                count += 1
                continue
            msg = json.loads(frame)
            if msg.get("op") == "advertise" and not subscribed:
                subs = [{"id": i, "channelId": c["id"]}
                        for i, c in enumerate(msg["channels"]) if c["topic"] in CLIENT_TOPICS]
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                subscribed = True
    except websockets.exceptions.ConnectionClosed:
        pass
    return count


if __name__ == "__main__":
    print(asyncio.run(_client(int(sys.argv[1]))))
