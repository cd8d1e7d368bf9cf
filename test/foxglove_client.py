"""A small Foxglove WebSocket protocol client for the tests (``websockets``).

Speaks the Foxglove WebSocket protocol as the Foxglove app does (subprotocol
``foxglove.sdk.v1``, which foxglove-sdk 0.30 serves; it is the protocol first
published as ``foxglove.websocket.v1``, offered too): reads the server's
JSON ``serverInfo`` and ``advertise`` messages, sends ``subscribe``, and
parses binary message frames (opcode 1, subscription id u32, log time u64,
payload), independently of the server's SDK.
"""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import time

import websockets

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


class FoxgloveClient:
    def __init__(self, ws):
        self.ws = ws
        self.server_info = None
        self.channels = {}              # topic -> advertised channel
        self.subscriptions = {}         # subscription id -> topic
        self.messages = []              # (topic, log_time_ns, payload)

    @classmethod
    async def connect(cls, port: int, deadline: float):
        """Connect to 127.0.0.1:port, retrying until ``deadline`` (monotonic)."""
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}",
                                              subprotocols=SUBPROTOCOLS, max_size=None, compression=None,
                                              open_timeout=2)
                return cls(ws)
            except (OSError, websockets.exceptions.InvalidHandshake, asyncio.TimeoutError):
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.05)

    def _take(self, frame) -> None:
        if isinstance(frame, bytes):
            if frame[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                if sub in self.subscriptions:
                    self.messages.append((self.subscriptions[sub], log_time, frame[13:]))
            return
        msg = json.loads(frame)
        if msg["op"] == "serverInfo":
            self.server_info = msg
        elif msg["op"] == "advertise":
            for channel in msg["channels"]:
                self.channels[channel["topic"]] = channel
        elif msg["op"] == "unadvertise":
            gone = set(msg["channelIds"])
            self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}

    async def receive_until(self, condition, deadline: float) -> bool:
        """Read frames until ``condition(self)`` or the deadline (or the server closes);
        the condition is checked at least every 0.1 s, frames or not."""
        while not condition(self):
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                frame = await asyncio.wait_for(self.ws.recv(), timeout=min(left, 0.1))
            except asyncio.TimeoutError:
                continue
            except websockets.exceptions.ConnectionClosed:
                return condition(self)
            self._take(frame)
        return True

    async def subscribe(self, topics) -> None:
        subs = []
        for topic in topics:
            sub_id = len(self.subscriptions) + 1
            self.subscriptions[sub_id] = topic
            subs.append({"id": sub_id, "channelId": self.channels[topic]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def received(self, topic):
        return [(t, payload) for top, t, payload in self.messages if top == topic]

    async def close(self):
        await self.ws.close()


def schema_bytes(channel) -> bytes:
    """An advertised channel's schema: base64 for binary encodings (protobuf)."""
    if channel.get("schemaEncoding") in ("protobuf", "flatbuffer"):
        return base64.b64decode(channel["schema"])
    return channel["schema"].encode()


def protobuf_class(channel):
    """The message class of an advertised protobuf channel, built from its
    FileDescriptorSet with the ``protobuf`` library (independent of the SDK)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_bytes(channel))
    pool = descriptor_pool.DescriptorPool()
    for proto in fds.file:
        pool.Add(proto)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
