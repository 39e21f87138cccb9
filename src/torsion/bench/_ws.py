"""The client side of the Foxglove WebSocket protocol, for the live view's benchmark and tests: the
JSON control frames (serverInfo, advertise, subscribe) and the binary message frames (opcode 1:
uint32 subscription id, uint64 log time ns, payload; little-endian). Payloads are kept as they came;
:meth:`FoxgloveClient.typestore` decodes CDR ones with the advertised ros2msg schemas alone."""
from __future__ import annotations

import json
import struct
import threading
import time
from collections import defaultdict
from typing import Any

from torsion.errors import TorsionError

#: the protocol's v1 name first; foxglove-sdk's server (0.30) answers only its current name
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
OP_MESSAGE_DATA = 0x01


class FoxgloveClient:
    """Connect, read serverInfo; ``read_advertise`` the channels; ``subscribe`` topics, then a thread
    collects every message frame: ``messages[topic] = [(log_time_ns, payload), ...]``."""

    def __init__(self, port: int, host: str = "127.0.0.1", timeout_s: float = 10.0) -> None:
        from websockets.sync.client import connect
        from websockets.typing import Subprotocol
        self.ws = connect(f"ws://{host}:{port}", subprotocols=[Subprotocol(s) for s in SUBPROTOCOLS],
                          open_timeout=timeout_s, max_size=None)
        self.ws.__enter__()
        self.subprotocol = self.ws.subprotocol
        self.info: dict[str, Any] = json.loads(self.ws.recv(timeout=timeout_s))
        if self.info.get("op") != "serverInfo":
            raise TorsionError(f"live view: expected serverInfo first, got {self.info!r:.200}")
        self.channels: dict[str, dict[str, Any]] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
        self.subs: dict[int, str] = {}
        self.last_rx = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def read_advertise(self, topics: set[str], timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        while not topics <= set(self.channels) and time.monotonic() < end:
            msg = json.loads(self.ws.recv(timeout=max(0.1, end - time.monotonic())))
            if msg["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in msg["channels"]})
        if not topics <= set(self.channels):
            raise TorsionError(f"live view: not advertised: {sorted(topics - set(self.channels))}")

    def subscribe(self, topics: list[str]) -> None:
        subs = []
        for t in topics:
            i = len(self.subs) + 1
            self.subs[i] = t
            subs.append({"id": i, "channelId": self.channels[t]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        if self._thread is None:
            self._thread = threading.Thread(target=self._collect, daemon=True)
            self._thread.start()

    def _collect(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except Exception:  # noqa: BLE001 - the connection closed
                return
            if isinstance(frame, bytes) and frame[0] == OP_MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                self.messages[self.subs[sub_id]].append((log_time, frame[13:]))
                self.last_rx = time.monotonic()

    def quiet_for(self, seconds: float, timeout_s: float = 30.0) -> None:
        """Wait until nothing arrived for ``seconds`` (what was on its way is in)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() - self.last_rx < seconds and time.monotonic() < end:
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        self.ws.close()

    def typestore(self) -> Any:
        from torsion.bag.msgdefs import typestore_from_schemas
        return typestore_from_schemas((c["schemaName"], c["schemaEncoding"], c["schema"])
                                      for c in self.channels.values() if c["encoding"] == "cdr")
