"""Helpers for tests that run a real edge server (in this process, on loopback) and real
clients: frames, JPEGs, raw requests, waiting on conditions with timeouts."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zmq
import zmq.asyncio

from a3d.msgs import OffloadReply, OffloadRequest
from a3d.wire import PROTOCOL_VERSION
from groundstation.config import EdgeServerConfig
from groundstation.server import EdgeServer
from onboard.io.offload_client import OffloadClient, OffloadClientConfig, OffloadResult

LOOPBACK = "tcp://127.0.0.1:*"
BASE = EdgeServerConfig(
    bind=LOOPBACK,
    pub_bind=LOOPBACK,
    insecure=True,
    engine="onnx",
    stats_interval_s=60.0,
    shutdown_timeout_s=1.0,
)


def frame(seed: int = 0, size: int = 448) -> np.ndarray:
    """A road-ish gray frame: smooth structure plus noise (varied content per seed)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    img = 120 + 50 * np.sin((5 + seed) * x + 2 * y) + rng.normal(0, 15, (size, size))
    return np.clip(img, 0, 255).astype(np.uint8)


def jpeg(resolution_px: int = 224, quality: int = 80, seed: int = 0) -> bytes:
    img = cv2.resize(frame(seed), (resolution_px, resolution_px), interpolation=cv2.INTER_LINEAR)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return bytes(buf)


def slow_profile(tmp: Path, latency_s: float) -> str:
    """An edge profile that pads every inference to ``latency_s`` (a slow workstation)."""
    path = tmp / "slow_edge.json"
    lat = [latency_s, latency_s]
    path.write_text(
        json.dumps(
            {
                "name": "slow",
                "kind": "edge",
                "source": "test",
                "cores": [0.1, 64],
                "latency_s": {"448": lat, "224": lat, "112": lat},
            }
        )
    )
    return str(path)


@contextlib.asynccontextmanager
async def running_server(**overrides: Any) -> AsyncIterator[EdgeServer]:
    server = EdgeServer(replace(BASE, **overrides))
    await server.start()
    stop = asyncio.Event()
    task = asyncio.create_task(server.serve_until(stop))
    try:
        yield server
    finally:
        stop.set()
        await asyncio.wait_for(task, 30)


@contextlib.asynccontextmanager
async def client(
    server: EdgeServer, drone_id: str = "d1", wait: bool = True, **kw: Any
) -> AsyncIterator[OffloadClient]:
    c = OffloadClient(OffloadClientConfig(server.endpoint, drone_id, server.pub_endpoint, **kw))
    await c.start()
    if wait:
        assert await c.wait_connected(10.0), c.auth_error or "no connection"
    try:
        yield c
    finally:
        await c.close()


async def offload(
    c: OffloadClient,
    data: bytes,
    resolution_px: int = 224,
    deadline_s: float = 10.0,
    bandwidth_mbit_s: float = float("nan"),
) -> OffloadResult:
    now = time.monotonic_ns()
    return await c.offload(
        data,
        resolution_px=resolution_px,
        jpeg_quality=80,
        capture_time_ns=now,
        deadline_ns=now + int(deadline_s * 1e9),
        bandwidth_mbit_s=bandwidth_mbit_s,
    )


async def wait_for(cond: Callable[[], bool], timeout_s: float = 10.0, what: str = "") -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not cond():
        if loop.time() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what or cond}")
        await asyncio.sleep(0.005)


def request_header(drone_id: str = "d1", seq: int = 1, **kw: Any) -> bytes:
    fields: dict[str, Any] = dict(
        protocol_version=PROTOCOL_VERSION,
        drone_id=drone_id,
        sequence=seq,
        capture_time_ns=seq,
        resolution_px=224,
        jpeg_quality=80,
        deadline_after_ns=5 * 10**9,
        bandwidth_mbit_s=5.0,
    )
    fields.update(kw)
    return OffloadRequest(**fields).SerializeToString()


class RawDrone:
    """A DEALER that sends whatever frames it is given (for malformed input)."""

    def __init__(self, ctx: zmq.asyncio.Context, endpoint: str) -> None:
        self.sock = ctx.socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(endpoint)

    async def send(self, frames: list[bytes]) -> None:
        await self.sock.send_multipart(frames)

    async def recv(self, timeout_s: float = 10.0) -> OffloadReply:
        frames = await asyncio.wait_for(self.sock.recv_multipart(), timeout_s)
        assert len(frames) == 1
        reply = OffloadReply()
        reply.ParseFromString(frames[0])
        return reply

    async def ask(self, frames: list[bytes], timeout_s: float = 10.0) -> OffloadReply:
        await self.send(frames)
        return await self.recv(timeout_s)

    def close(self) -> None:
        self.sock.close(0)
