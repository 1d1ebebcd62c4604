"""A Foxglove WebSocket client for the tests, written from the protocol spec (foxglove/ws-protocol
docs/spec.md), not from the SDK: the bridge is checked against the protocol, not against
itself.

JSON text frames carry ``op`` messages; binary frames start with a 1-byte opcode. Server ->
client Message Data: ``0x01, u32 subscription id, u64 log time (ns), payload``; client ->
server Client Message Data: ``0x01, u32 client channel id, payload``; little-endian.
``foxglove-sdk`` 0.30 names the protocol ``foxglove.sdk.v1`` (it refuses a handshake offering
only the older name ``foxglove.websocket.v1``), so both are offered, as Foxglove's app does.
"""

from __future__ import annotations

import json
import struct
import time
from typing import Any

from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
MESSAGE_DATA = 0x01
PATIENCE_S = 15.0


class FoxgloveClient:
    """One connection: the server's info and advertised channels, subscriptions, publishing."""

    def __init__(self, url: str) -> None:
        # entered at once: the connection lives as long as this object (closed by close())
        connection = connect(url, subprotocols=list(SUBPROTOCOLS), open_timeout=10)
        self.ws: ClientConnection = connection.__enter__()
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> advertised channel
        self._subscriptions: dict[int, str] = {}  # subscription id -> topic
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time ns, payload)

    def close(self) -> None:
        """Close the WebSocket."""
        self.ws.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _receive_one(self, timeout: float) -> None:
        frame = self.ws.recv(timeout=timeout)
        if isinstance(frame, str):
            message = json.loads(frame)
            if message["op"] == "serverInfo":
                self.server_info = message
            elif message["op"] == "advertise":
                for channel in message["channels"]:
                    self.channels[channel["topic"]] = channel
            return
        if frame[0] == MESSAGE_DATA:
            subscription, log_time = struct.unpack_from("<IQ", frame, 1)
            self.messages.append((self._subscriptions[subscription], log_time, frame[13:]))

    def receive_until(self, condition, timeout: float = PATIENCE_S) -> bool:
        """Read frames until ``condition()`` holds; False if it does not within ``timeout``."""
        deadline = time.monotonic() + timeout
        while not condition():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                self._receive_one(min(left, 0.5))
            except TimeoutError:
                continue
        return True

    def subscribe(self, topics: list[str]) -> None:
        """Subscribe to the advertised channels of ``topics`` (advertised before: see
        receive_until)."""
        subscriptions = []
        for topic in topics:
            subscription_id = len(self._subscriptions) + 1
            self._subscriptions[subscription_id] = topic
            subscriptions.append({"id": subscription_id, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def received(self, topic: str) -> list[dict[str, Any]]:
        """The JSON messages received so far on ``topic``, oldest first."""
        return [json.loads(payload) for name, _, payload in self.messages if name == topic]

    def advertise(self, channel_id: int, topic: str, schema_name: str, encoding="json") -> None:
        """Advertise a client channel ``channel_id`` publishing ``schema_name`` on ``topic``."""
        channel = {"id": channel_id, "topic": topic, "encoding": encoding}
        channel["schemaName"] = schema_name
        self.ws.send(json.dumps({"op": "advertise", "channels": [channel]}))

    def unadvertise(self, channel_id: int) -> None:
        """Withdraw the client channel ``channel_id``."""
        self.ws.send(json.dumps({"op": "unadvertise", "channelIds": [channel_id]}))

    def publish(self, channel_id: int, payload: dict[str, Any] | bytes) -> None:
        """Send ``payload`` (bytes as they are, a dict as JSON) on client channel
        ``channel_id``."""
        data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
        self.ws.send(struct.pack("<BI", MESSAGE_DATA, channel_id) + data)


def twist(x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> dict[str, Any]:
    """A ``geometry_msgs/Twist`` as Foxglove's Teleop panel sends it (JSON)."""
    return {"linear": {"x": x, "y": y, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": yaw}}


def pose_stamped(x: float, y: float, yaw: float, frame_id: str = "world") -> dict[str, Any]:
    """A ``geometry_msgs/PoseStamped`` as the 3D panel's pose tool sends it (JSON)."""
    import math

    return {
        "header": {"stamp": {"sec": 0, "nsec": 0}, "frame_id": frame_id},
        "pose": {
            "position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
        },
    }
