"""A raw viser client: speaks viser 1.1.1's websocket protocol without a browser.

Handshake: a websocket with subprotocol ``viser-v<version>``; the server then counts the
client as connected after its first ``ViewerCameraMessage`` (viser/_viser.py). Messages
client -> server are one msgpack map with a ``type`` key (Message.deserialize); server ->
client frames are [8 B inner length][8 B compressed length][zstd msgpack][raw buffers]
(viser/infra/_infra.py, _message_producer). The browser only ever sends
``GuiUpdateMessage {uuid, updates: {"value": v}}`` for a control.

Also runnable: ``python tests/raw_client.py PORT --clients 30 --seconds 20`` runs a load
of churning clients (plus optionally one stalled one) and prints one JSON line.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import random
import socket
import struct
import time
from typing import Any

import msgspec.msgpack
import viser
import websockets
import zstandard

SUBPROTOCOL = f"viser-v{viser.__version__}"
CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0],
          "position": [1.9, -2.7, 2.1], "fov": 1.0, "near": 0.01, "far": 100.0,
          "image_height": 480, "image_width": 640, "look_at": [0.0, 0.0, 0.5],
          "up_direction": [0.0, 0.0, 1.0]}


def encode(message: dict[str, Any]) -> bytes:
    return msgspec.msgpack.encode(message)


def gui_update(uuid: str, value: Any, **extra: Any) -> bytes:
    """What a browser sends when a control changes (extra keys: what a browser never sends)."""
    return encode({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value, **extra}})


def decode_frame(frame: bytes, dctx: zstandard.ZstdDecompressor) -> list[dict[str, Any]]:
    inner_len, comp_len = struct.unpack_from("<QQ", frame)
    inner = dctx.decompress(frame[16:16 + comp_len], max_output_size=inner_len)
    return msgspec.msgpack.decode(inner)["messages"]


class RawClient:
    """One connection; keeps the last value it was told for every GUI uuid."""

    def __init__(self, port: int) -> None:
        self.url = f"ws://127.0.0.1:{port}"
        self.values: dict[str, Any] = {}
        self.bytes = 0
        self.ws: Any = None
        self._dctx = zstandard.ZstdDecompressor()
        self._reader: asyncio.Task | None = None

    async def __aenter__(self) -> RawClient:
        self.ws = await websockets.connect(self.url, subprotocols=[SUBPROTOCOL],
                                           max_size=None, compression=None)
        await self.ws.send(encode(CAMERA))
        self._reader = asyncio.create_task(self._read())
        return self

    async def __aexit__(self, *_exc: object) -> None:
        if self._reader is not None:
            self._reader.cancel()
        await self.ws.close()

    async def _read(self) -> None:
        try:
            async for frame in self.ws:
                self.bytes += len(frame)
                for m in decode_frame(frame, self._dctx):
                    if m.get("type") == "GuiUpdateMessage" and "value" in m["updates"]:
                        self.values[m["uuid"]] = m["updates"]["value"]
                    elif m.get("type", "").startswith("Gui") and "value" in m and "uuid" in m:
                        self.values[m["uuid"]] = m["value"]  # the control's creation
        except websockets.ConnectionClosed:
            pass

    async def send(self, data: bytes) -> None:
        await self.ws.send(data)

    async def set(self, uuid: str, value: Any, **extra: Any) -> None:
        """Like a browser: show the value locally, then send it."""
        self.values[uuid] = value
        await self.ws.send(gui_update(uuid, value, **extra))


def stalled_socket(port: int) -> socket.socket:
    """A client that completes the handshake, says hello, then never reads again."""
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
               f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n"
               ).encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += s.recv(1)  # byte by byte: read nothing past the handshake
    assert b" 101 " in head.split(b"\r\n", 1)[0], head
    payload, mask = encode(CAMERA), os.urandom(4)
    n = len(payload)
    header = bytes([0x82]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) +
                              struct.pack(">H", n))
    s.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
    return s


async def churn(port: int, clients: int, seconds: float, stalled: bool = False,
                life: tuple[float, float] = (2.0, 6.0), seed: int = 0) -> dict[str, Any]:
    """`clients` connections, each reconnecting after a random 2-6 s life, for `seconds`.

    Returns per-client MB/s (bytes over connected time, summed over its lives),
    connection counts and failures."""
    rng = random.Random(seed)
    end = time.perf_counter() + seconds
    per_client: list[tuple[int, float]] = [(0, 0.0)] * clients
    stats = {"connections": 0, "failures": 0}
    stall = stalled_socket(port) if stalled else None

    async def one(i: int) -> None:
        await asyncio.sleep(rng.uniform(0, 1.0))  # do not all knock at once
        total_b, total_t = 0, 0.0
        while time.perf_counter() < end - 0.5:
            t0 = time.perf_counter()
            try:
                async with RawClient(port) as c:
                    stats["connections"] += 1
                    await asyncio.sleep(min(rng.uniform(*life), max(0.0, end - t0)))
                    total_b += c.bytes
            except (OSError, websockets.WebSocketException):
                stats["failures"] += 1
                await asyncio.sleep(0.2)
            total_t += time.perf_counter() - t0
        per_client[i] = (total_b, total_t)

    await asyncio.gather(*(one(i) for i in range(clients)))
    if stall is not None:
        stall.close()
    rates = [b / t / 1e6 for b, t in per_client if t > 0]
    return {"clients": clients, "seconds": seconds, **stats,
            "mb_per_s_max": max(rates, default=0.0),
            "mb_per_s_mean": sum(rates) / max(1, len(rates))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("--clients", type=int, default=30)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--stalled", action="store_true")
    a = ap.parse_args()
    print(json.dumps(asyncio.run(churn(a.port, a.clients, a.seconds, a.stalled))), flush=True)


if __name__ == "__main__":
    main()
