"""The live view with the official npm client, ``@foxglove/ws-protocol``.

npm installs the client and ``ws`` into a temporary directory (skipped, with
the reason, only when npm cannot reach its registry).  Against ``delayed-arm
play BAG --foxglove --wait-for-subscribers 1``: offering only
``foxglove.websocket.v1`` (the client's default) it is refused; offering
``foxglove.sdk.v1`` it gets every /joint_states of the bag from the first.
"""

from __future__ import annotations

import json
import subprocess

import pytest

from experiment_helpers import kill_all, run_cli, start_cli
from test_foxglove import Lines

pytestmark = pytest.mark.processes

OFFLINE = ("ENOTFOUND", "EAI_AGAIN", "ETIMEDOUT", "ECONNREFUSED", "ECONNRESET", "ENETUNREACH")

CLIENT = r"""
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const [port, subprotocol, want] = process.argv.slice(2);
const ws = new WebSocket(`ws://127.0.0.1:${port}`, [subprotocol]);
const client = new FoxgloveClient({ ws });
const stamps = [];
const finish = (result) => { console.log(JSON.stringify(result)); process.exit(0); };
client.on("error", (e) => finish({ error: String((e && e.message) || e), stamps }));
client.on("close", () => finish({ protocol: ws.protocol, stamps }));
client.on("advertise", (channels) => {
  for (const c of channels) if (c.topic === "/joint_states") client.subscribe(c.id);
});
client.on("message", ({ timestamp }) => {
  stamps.push(Number(timestamp));
  if (stamps.length >= Number(want)) finish({ protocol: ws.protocol, stamps });
});
setTimeout(() => finish({ error: "timeout", stamps }), 60000);
"""


@pytest.fixture(scope="module")
def npm_client(tmp_path_factory):
    where = tmp_path_factory.mktemp("npm")
    try:
        done = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--loglevel=error",
                               "@foxglove/ws-protocol@0.8", "ws@8"], cwd=where,
                              capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        pytest.skip("npm install timed out: the npm registry is not reachable")
    if done.returncode != 0:
        if any(code in done.stderr for code in OFFLINE):
            pytest.skip(f"npm cannot reach its registry: {done.stderr.strip().splitlines()[0]}")
        pytest.fail(f"npm install failed: {done.stderr}")
    (where / "client.js").write_text(CLIENT)
    return where


def connect(npm_client, port, subprotocol, want):
    done = subprocess.run(["node", "client.js", str(port), subprotocol, str(want)],
                          cwd=npm_client, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_npm_client_connects_with_foxglove_sdk_v1_only(npm_client, tmp_path):
    bag = tmp_path / "bag"
    made = run_cli("run", "--headless", "--duration", "0.2", "--out", bag, "--no-progress",
                   "--no-report")
    assert made.returncode == 0, made.stderr
    proc = start_cli("play", bag, "--foxglove", "--foxglove-port", "0",
                     "--wait-for-subscribers", "1")
    try:
        lines = Lines(proc)
        port = lines.port()
        refused = connect(npm_client, port, "foxglove.websocket.v1", 1)
        served = connect(npm_client, port, "foxglove.sdk.v1", 1000)
        assert lines.end_run() == 0
    finally:
        kill_all(proc)
    assert "400" in refused["error"] and not refused["stamps"]
    assert served["protocol"] == "foxglove.sdk.v1"
    assert served["stamps"] == [k * 200_000 for k in range(1000)]     # from t = 0, in order
