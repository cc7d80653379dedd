"""A Foxglove WebSocket server (the protocol Foxglove, Lichtblick and foxglove_bridge speak), on the standard
library: serverInfo, advertise / unadvertise, subscribe / unsubscribe, message data, status.

Why not foxglove-sdk's server: it answers only the `foxglove.sdk.v1` subprotocol (HTTP 400 to
`foxglove.websocket.v1`, what older Foxglove and every Lichtblick ask for), and the bridge needs a
subscription sent right after an advertisement to hold. Here both subprotocols are accepted (the client's
first one this server knows is the one answered; the messages are the same), and channels are added and
advertised, and subscriptions checked, under one lock: a client is told of a channel only once it is in the
table its subscriptions are checked against, so "Unknown channel ID" goes only to ids never advertised.

A latched channel (add_channel(latched=True): /tf_static, transient-local topics) keeps its distinct messages
(the last 16) and gives them to each new subscription, as a late-joining ROS 2 subscriber gets them.

Each client has a writer thread and a queue: control messages (JSON) always go; message data beyond
`backlog` per client drops its oldest (a slow client sees the latest, the bus never waits).
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import socket
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

__all__ = ["SUBPROTOCOLS", "Channel", "FoxgloveServer"]

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
_GUID = b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
_MAX_HEADER = 64 * 1024
_MAX_CLIENT_FRAME = 16 * 1024 * 1024  # what a client may send in one message (JSON requests)


@dataclass(frozen=True)
class Channel:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str

    def advertisement(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "topic": self.topic,
            "encoding": self.encoding,
            "schemaName": self.schema_name,
            "schema": self.schema,
            "schemaEncoding": self.schema_encoding,
        }


def _frame(opcode: int, payload: bytes) -> bytes:
    n = len(payload)
    if n < 126:
        head = struct.pack("!BB", 0x80 | opcode, n)
    elif n < 1 << 16:
        head = struct.pack("!BBH", 0x80 | opcode, 126, n)
    else:
        head = struct.pack("!BBQ", 0x80 | opcode, 127, n)
    return head + payload


def _read_exact(sock: socket.socket, n: int) -> bytes:
    out = bytearray()
    while len(out) < n:
        chunk = sock.recv(n - len(out))
        if not chunk:
            raise ConnectionError("closed")
        out += chunk
    return bytes(out)


@dataclass(eq=False)
class _Client:
    sock: socket.socket
    address: str
    protocol: str
    backlog: int
    subscriptions: dict[int, int] = field(default_factory=dict)  # subscription id -> channel id
    queue: deque[tuple[bool, bytes]] = field(default_factory=deque)  # (is data, frame)
    ready: threading.Condition = field(default_factory=threading.Condition)
    closed: bool = False
    data_queued: int = 0
    dropped: int = 0

    def send(self, frame: bytes, data: bool = False) -> None:
        with self.ready:
            if self.closed:
                return
            if data and self.data_queued >= self.backlog:  # drop the oldest message data, keep control
                for i, (is_data, _) in enumerate(self.queue):
                    if is_data:
                        del self.queue[i]
                        self.data_queued -= 1
                        self.dropped += 1
                        break
            self.queue.append((data, frame))
            self.data_queued += data
            self.ready.notify()

    def send_json(self, message: dict[str, Any]) -> None:
        self.send(_frame(0x1, json.dumps(message, separators=(",", ":")).encode()))

    def write_loop(self) -> None:
        while True:
            with self.ready:
                while not self.queue and not self.closed:
                    self.ready.wait()
                if self.closed:
                    return
                data, frame = self.queue.popleft()
                self.data_queued -= data
            try:
                self.sock.sendall(frame)
            except OSError:
                self.close()
                return

    def close(self) -> None:
        with self.ready:
            self.closed = True
            self.ready.notify_all()
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)
        self.sock.close()


class FoxgloveServer:
    """Serves channels to Foxglove WebSocket clients on host:port (0: any free port)."""

    def __init__(self, name: str = "physpose", host: str = "127.0.0.1", port: int = 8765, backlog: int = 1024):
        self.name = name
        self.backlog = backlog
        self.session_id = str(time.time_ns())
        self._lock = threading.Lock()  # the channel table, the clients and their subscriptions
        self._channels: dict[int, Channel] = {}
        self._clients: list[_Client] = []
        self._next_id = 1
        self._latched: dict[int, list[tuple[bytes, int]]] = {}  # per latched channel: (message, log time)
        self._listener = socket.create_server((host, port), reuse_port=False)
        self._listener.settimeout(0.2)
        self.port: int = self._listener.getsockname()[1]
        self._stopping = threading.Event()
        self._accepting = threading.Thread(target=self._accept_loop, name="foxglove-accept", daemon=True)
        self._accepting.start()

    # -- channels ---------------------------------------------------------------------------------

    def add_channel(
        self, topic: str, encoding: str, schema_name: str, schema: str, schema_encoding: str, latched: bool = False
    ) -> int:
        """A new channel, advertised to every client; its id."""
        with self._lock:
            channel = Channel(self._next_id, topic, encoding, schema_name, schema, schema_encoding)
            self._next_id += 1
            self._channels[channel.id] = channel
            if latched:
                self._latched[channel.id] = []
            for client in self._clients:
                client.send_json({"op": "advertise", "channels": [channel.advertisement()]})
        return channel.id

    def log(self, channel_id: int, data: bytes, log_time_ns: int) -> int:
        """Sends a message to each client subscribed to the channel; how many that was."""
        with self._lock:
            targets = [(c, s) for c in self._clients for s, ch in c.subscriptions.items() if ch == channel_id]
            kept = self._latched.get(channel_id)
            if kept is not None and all(data != k for k, _ in kept):
                kept[:] = [*kept, (data, log_time_ns)][-16:]
        for client, sub in targets:
            client.send(_frame(0x2, struct.pack("<BIQ", 1, sub, log_time_ns) + data), data=True)
        return len(targets)

    @property
    def clients(self) -> int:
        with self._lock:
            return len(self._clients)

    def subscribers(self, channel_id: int) -> int:
        with self._lock:
            return sum(ch == channel_id for c in self._clients for ch in c.subscriptions.values())

    def stop(self) -> None:
        self._stopping.set()
        self._accepting.join(timeout=3.0)
        self._listener.close()
        with self._lock:
            clients, self._clients = self._clients, []
        for client in clients:
            client.close()

    # -- connections ------------------------------------------------------------------------------

    def _accept_loop(self) -> None:
        while not self._stopping.is_set():
            try:
                sock, address = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            threading.Thread(
                target=self._serve, args=(sock, f"{address[0]}:{address[1]}"), name="foxglove-client", daemon=True
            ).start()

    def _handshake(self, sock: socket.socket) -> str | None:
        """Reads the HTTP upgrade request and answers it; the subprotocol chosen, or None (refused)."""
        request = b""
        while b"\r\n\r\n" not in request:
            chunk = sock.recv(4096)
            if not chunk or len(request) > _MAX_HEADER:
                return None
            request += chunk
        lines = request.split(b"\r\n\r\n", 1)[0].decode("latin-1").split("\r\n")
        headers: dict[str, str] = {}
        for line in lines[1:]:
            key, _, value = line.partition(":")
            headers[key.strip().lower()] = (headers.get(key.strip().lower(), "") + "," + value.strip()).strip(",")
        offered = [p.strip() for p in headers.get("sec-websocket-protocol", "").split(",") if p.strip()]
        chosen = next((p for p in offered if p in SUBPROTOCOLS), None)
        key = headers.get("sec-websocket-key", "")
        if "websocket" not in headers.get("upgrade", "").lower() or not key or chosen is None:
            why = f"a WebSocket upgrade with subprotocol {' or '.join(SUBPROTOCOLS)}".encode()
            sock.sendall(
                b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nContent-Length: "
                + str(len(why) + 9).encode()
                + b"\r\n\r\nExpected "
                + why
            )
            return None
        accept = base64.b64encode(hashlib.sha1(key.encode() + _GUID).digest()).decode()  # RFC 6455's accept key
        sock.sendall(
            (
                f"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                f"Sec-WebSocket-Accept: {accept}\r\n"
                f"Sec-WebSocket-Protocol: {chosen}\r\n\r\n"
            ).encode()
        )
        return chosen

    def _serve(self, sock: socket.socket, address: str) -> None:
        sock.settimeout(30.0)
        try:
            protocol = self._handshake(sock)
        except (OSError, UnicodeDecodeError):
            protocol = None
        if protocol is None:
            sock.close()
            return
        sock.settimeout(None)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        client = _Client(sock, address, protocol, self.backlog)
        writer = threading.Thread(target=client.write_loop, name="foxglove-send", daemon=True)
        writer.start()
        with self._lock:  # the table as it is, then every channel added after: nothing missed, nothing twice
            client.send_json(
                {
                    "op": "serverInfo",
                    "name": self.name,
                    "capabilities": [],
                    "supportedEncodings": [],
                    "metadata": {},
                    "sessionId": self.session_id,
                }
            )
            if self._channels:
                client.send_json({"op": "advertise", "channels": [c.advertisement() for c in self._channels.values()]})
            self._clients.append(client)
        try:
            self._read_loop(client)
        except (OSError, ConnectionError, ValueError):
            pass
        finally:
            with self._lock:
                if client in self._clients:
                    self._clients.remove(client)
            client.close()

    def _read_loop(self, client: _Client) -> None:
        message, kind = bytearray(), 0
        while not client.closed:
            b0, b1 = _read_exact(client.sock, 2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                (n,) = struct.unpack("!H", _read_exact(client.sock, 2))
            elif n == 127:
                (n,) = struct.unpack("!Q", _read_exact(client.sock, 8))
            if n > _MAX_CLIENT_FRAME:
                raise ValueError("frame too large")
            mask = _read_exact(client.sock, 4) if b1 & 0x80 else b"\0\0\0\0"
            raw = _read_exact(client.sock, n)
            payload = bytes(b ^ mask[i % 4] for i, b in enumerate(raw)) if any(mask) else raw
            if opcode == 0x8:  # close: answer it
                client.send(_frame(0x8, payload[:2]))
                time.sleep(0.05)
                return
            if opcode == 0x9:
                client.send(_frame(0xA, payload))
                continue
            if opcode == 0xA:
                continue
            if opcode in (0x1, 0x2):
                message, kind = bytearray(payload), opcode
            else:  # continuation
                message += payload
            if b0 & 0x80 and kind == 0x1:
                self._request(client, json.loads(bytes(message)))

    def _request(self, client: _Client, request: dict[str, Any]) -> None:
        op = request.get("op")
        if op == "subscribe":
            unknown = []
            with self._lock:
                for sub in request.get("subscriptions", []):
                    channel_id = int(sub.get("channelId", -1))
                    if channel_id not in self._channels:
                        unknown.append(channel_id)
                        continue
                    client.subscriptions[int(sub["id"])] = channel_id
                    for data, log_time_ns in self._latched.get(channel_id, []):
                        client.send(_frame(0x2, struct.pack("<BIQ", 1, int(sub["id"]), log_time_ns) + data), data=True)
            for channel_id in unknown:
                client.send_json({"op": "status", "level": 2, "message": f"Unknown channel ID: {channel_id}"})
        elif op == "unsubscribe":
            with self._lock:
                for sub in request.get("subscriptionIds", []):
                    client.subscriptions.pop(int(sub), None)
