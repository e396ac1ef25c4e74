"""A minimal Foxglove WebSocket protocol client for the tests (the `websockets` package).

Protocol: https://github.com/foxglove/ws-protocol (subprotocol ``foxglove.websocket.v1``; the
SDK also speaks ``foxglove.sdk.v1``). The server sends ``serverInfo`` and ``advertise`` (JSON
text); the client sends ``subscribe``; messages arrive as binary frames: opcode 0x01, uint32
subscription id, uint64 receive time (ns), then the payload in the channel's encoding.
Protobuf payloads are decoded with the FileDescriptorSet the server advertises.
"""

from __future__ import annotations

import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


@dataclass
class FoxClient:
    url: str
    ws: ClientConnection | None = None
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)  # topic -> advertisement
    server_info: dict[str, Any] = field(default_factory=dict)
    _subs: dict[int, str] = field(default_factory=dict)  # subscription id -> topic

    def __enter__(self) -> FoxClient:
        self._cm = connect(self.url, subprotocols=SUBPROTOCOLS, open_timeout=10)  # type: ignore[arg-type]
        self.ws = self._cm.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._cm.__exit__(None, None, None)

    def _handle_text(self, text: str) -> None:
        msg = json.loads(text)
        if msg.get("op") == "serverInfo":
            self.server_info = msg
        elif msg.get("op") == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch

    def wait_advertised(self, topics: list[str], timeout: float) -> None:
        assert self.ws is not None
        end = time.monotonic() + timeout
        while not all(t in self.channels for t in topics):
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"not advertised: {set(topics) - set(self.channels)}")
            frame = self.ws.recv(timeout=left)
            if isinstance(frame, str):
                self._handle_text(frame)

    def subscribe(self, topics: list[str]) -> None:
        assert self.ws is not None
        subs = []
        for i, t in enumerate(topics, start=1):
            self._subs[i] = t
            subs.append({"id": i, "channelId": self.channels[t]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def receive(self, want: dict[str, int], timeout: float) -> dict[str, list[bytes]]:
        """Payloads per topic until each topic in ``want`` has at least that many."""
        assert self.ws is not None
        got: dict[str, list[bytes]] = {t: [] for t in self._subs.values()}
        end = time.monotonic() + timeout
        while any(len(got[t]) < n for t, n in want.items()):
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(
                    f"timed out; received { ({t: len(v) for t, v in got.items()}) }"
                )
            frame = self.ws.recv(timeout=left)
            if isinstance(frame, str):
                self._handle_text(frame)
                continue
            if frame[0] == 0x01:
                sub_id, _ts = struct.unpack_from("<IQ", frame, 1)
                got[self._subs[sub_id]].append(bytes(frame[13:]))
        return got

    def decoder(self, topic: str) -> Any:
        """A protobuf message class for the channel's advertised schema."""
        ch = self.channels[topic]
        assert ch["encoding"] == "protobuf" and ch["schemaEncoding"] == "protobuf"
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))
