"""The drone side of the offload protocol against a bare ROUTER/PUB on loopback (a peer
this test drives frame by frame, to reach cases a well-behaved edge never produces)."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator

import numpy as np
import zmq
import zmq.asyncio

from a3d.msgs import EdgeAllocation, OffloadReply, OffloadRequest
from a3d.nav.edge_view import encode_for_edge
from a3d.wire import allocation_prefix
from onboard.io.offload_client import (
    OffloadClient,
    OffloadClientConfig,
    OffloadStatus,
)

MS = 1_000_000


@contextlib.asynccontextmanager
async def peers() -> AsyncIterator[tuple[zmq.asyncio.Socket, zmq.asyncio.Socket, OffloadClient]]:
    ctx = zmq.asyncio.Context()
    router = ctx.socket(zmq.ROUTER)
    router.setsockopt(zmq.LINGER, 0)
    router.bind("tcp://127.0.0.1:*")
    pub = ctx.socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.bind("tcp://127.0.0.1:*")
    cfg = OffloadClientConfig(
        router.getsockopt_string(zmq.LAST_ENDPOINT),
        "d1",
        pub.getsockopt_string(zmq.LAST_ENDPOINT),
    )
    c = OffloadClient(cfg)
    await c.start()
    try:
        assert await c.wait_connected(5)
        yield router, pub, c
    finally:
        await c.close()
        router.close(0)
        pub.close(0)
        ctx.term()


def reply_to(req: OffloadRequest, **kw: object) -> bytes:
    fields: dict[str, object] = {
        "protocol_version": 1,
        "drone_id": req.drone_id,
        "sequence": req.sequence,
    }
    fields.update(kw)
    return OffloadReply(**fields).SerializeToString()  # type: ignore[arg-type]


def send_args(deadline_ms: float) -> dict[str, int | bytes]:
    now = time.monotonic_ns()
    return {
        "resolution_px": 112,
        "jpeg_quality": 10,
        "capture_time_ns": now,
        "deadline_ns": now + int(deadline_ms * MS),
    }


async def recv_request(router: zmq.asyncio.Socket) -> tuple[bytes, OffloadRequest, bytes]:
    rid, head, data = await asyncio.wait_for(router.recv_multipart(), 5)
    req = OffloadRequest()
    req.ParseFromString(head)
    return rid, req, data


def test_request_header_and_reply_matching() -> None:
    async def run() -> None:
        async with peers() as (router, _, c):
            jpeg = encode_for_edge(np.zeros((480, 640, 3), np.uint8), 224, 60)
            now = time.monotonic_ns()
            task = asyncio.create_task(
                c.offload(
                    jpeg,
                    resolution_px=224,
                    jpeg_quality=60,
                    capture_time_ns=now - 5 * MS,
                    deadline_ns=now + 500 * MS,
                    bandwidth_mbit_s=8.0,
                )
            )
            rid, req, data = await recv_request(router)
            assert data == jpeg
            assert (req.drone_id, req.resolution_px, req.jpeg_quality) == ("d1", 224, 60)
            assert req.protocol_version == 1 and req.capture_time_ns == now - 5 * MS
            upload_ns = len(jpeg) * 8 / 8e6 * 1e9
            # Relative: what was left at sending, minus the upload at the reported rate.
            assert 500 * MS - upload_ns - 50 * MS < req.deadline_after_ns <= 500 * MS - upload_ns
            # A reply for another sequence, a reply of another drone and garbage first:
            await router.send_multipart([rid, reply_to(req, sequence=req.sequence + 9)])
            other = OffloadRequest(drone_id="d2", sequence=req.sequence)
            await router.send_multipart([rid, reply_to(other)])
            await router.send_multipart([rid, b"\xff\xff", b"extra"])
            alloc = EdgeAllocation(drone_id="d1", allocated_cores=2.5, epoch=1, timestamp_ns=7)
            await router.send_multipart(
                [rid, reply_to(req, steering_rad=0.25, collision_prob=0.1, allocation=alloc)]
            )
            res = await task
            assert res.ok and res.reply is not None
            assert res.reply.steering_rad == 0.25
            assert res.round_trip_ns > 0 and res.request_bytes > len(jpeg)
            assert c.counters.late_replies == 1 and c.counters.bad_replies == 2
            assert c.allocated_cores == 2.5  # state sync from the reply

    asyncio.run(run())


def test_timeout_error_and_expired() -> None:
    async def run() -> None:
        async with peers() as (router, _, c):
            now = time.monotonic_ns()
            t0 = time.monotonic()
            res = await c.offload(
                b"x",
                resolution_px=112,
                jpeg_quality=10,
                capture_time_ns=now,
                deadline_ns=now + 80 * MS,
            )
            assert res.status is OffloadStatus.TIMEOUT
            assert 0.07 < time.monotonic() - t0 < 0.3
            rid, req, _ = await recv_request(router)  # it was sent; answer late
            await router.send_multipart([rid, reply_to(req)])
            now = time.monotonic_ns()
            task = asyncio.create_task(
                c.offload(
                    b"x",
                    resolution_px=112,
                    jpeg_quality=10,
                    capture_time_ns=now,
                    deadline_ns=now + 2 * 10**9,
                )
            )
            rid, req, _ = await recv_request(router)
            await router.send_multipart(
                [rid, reply_to(req, error=OffloadReply.ERROR_SUPERSEDED, error_detail="newer")]
            )
            res = await task
            assert res.status is OffloadStatus.EDGE_ERROR and res.detail == "newer"
            assert c.counters.by_error == {"ERROR_SUPERSEDED": 1}
            assert c.counters.late_replies == 1
            # 10 ms left but 100 kB at 1 Mbit/s takes 0.8 s: not worth sending.
            now = time.monotonic_ns()
            res = await c.offload(
                b"x" * 100_000,
                resolution_px=448,
                jpeg_quality=95,
                capture_time_ns=now,
                deadline_ns=now + 10 * MS,
                bandwidth_mbit_s=1.0,
            )
            assert res.status is OffloadStatus.EXPIRED and res.sent_ns == 0

    asyncio.run(run())


def test_allocation_pushes_for_this_drone_only_newest_wins() -> None:
    async def run() -> None:
        async with peers() as (_, pub, c):
            seen: list[float] = []
            c.on_allocation(lambda a: seen.append(a.allocated_cores))

            def frame(drone: str, cores: float, t: int, epoch: int) -> bytes:
                a = EdgeAllocation(
                    drone_id=drone, allocated_cores=cores, timestamp_ns=t, epoch=epoch
                )
                return allocation_prefix(drone) + a.SerializeToString()

            # PUB drops until the subscription has reached it: publish until one arrives.
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 5
            while not seen and loop.time() < deadline:
                await pub.send(frame("d1", 1.0, 10, 1))
                await asyncio.sleep(0.01)
            assert seen, "no allocation arrived"
            await pub.send(frame("d10", 9.0, 20, 2))  # another drone: not ours
            await pub.send(frame("d1", 0.5, 5, 1))  # older round: ignored
            await pub.send(frame("d1", 3.0, 30, 2))
            while c.allocated_cores != 3.0 and loop.time() < deadline:
                await asyncio.sleep(0.005)
            assert c.allocated_cores == 3.0
            assert 9.0 not in seen and 0.5 not in seen

    asyncio.run(run())


def test_no_edge_means_unreachable_at_once() -> None:
    async def run() -> None:
        c = OffloadClient(OffloadClientConfig("tcp://127.0.0.1:9", "d1"))
        await c.start()
        try:
            now = time.monotonic_ns()
            t0 = time.monotonic()
            res = await c.offload(
                b"x",
                resolution_px=112,
                jpeg_quality=10,
                capture_time_ns=now,
                deadline_ns=now + 10**9,
            )
            assert res.status is OffloadStatus.UNREACHABLE
            assert time.monotonic() - t0 < 0.05
            assert math.isnan(c.allocated_cores)
        finally:
            await c.close()

    asyncio.run(run())
