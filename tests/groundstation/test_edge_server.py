"""A real edge server (loopback, random port) with real drone clients and real workers."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import zmq
import zmq.asyncio

from a3d.msgs import OffloadReply
from a3d.nav.edge_view import decode_gray_jpeg
from a3d.nav.engines import load_engine
from onboard.io.offload_client import OffloadStatus
from tests.groundstation.edge_harness import (
    RawDrone,
    client,
    jpeg,
    offload,
    request_header,
    running_server,
    slow_profile,
    wait_for,
)

pytestmark = pytest.mark.hil
E = OffloadReply.Error


def test_reply_matches_local_inference_with_the_fastest_engine() -> None:
    async def run() -> None:
        async with running_server(engine="fastest") as server, client(server) as c:
            local = load_engine("onnx", 1)
            for r in (448, 224, 112):
                data = jpeg(r, 70, seed=r)
                res = await offload(c, data, r, deadline_s=30.0)
                assert res.ok, res.detail
                assert res.reply is not None
                img = decode_gray_jpeg(data)
                assert img is not None
                want = local.infer(img, r)
                assert abs(res.reply.steering_rad - want.steering_rad) <= 1e-4
                assert abs(res.reply.collision_prob - want.collision_prob) <= 1e-4
                assert res.reply.capture_time_ns > 0
            # State sync: the reply carries this drone's allocation; the PUB pushes it too.
            assert res.reply.allocation.drone_id == "d1"
            assert res.reply.allocated_cores == res.reply.allocation.allocated_cores > 0
            await wait_for(lambda: c.counters.allocations >= 1, what="an allocation")
            assert c.allocated_cores == res.reply.allocated_cores

    asyncio.run(run())


def test_latest_wins_and_deadlines(tmp_path: Path) -> None:
    """With every inference padded to 0.3 s: a newer frame replaces the waiting one, and a
    request whose deadline passes while it waits is answered without being computed."""

    async def run() -> None:
        profile = slow_profile(tmp_path, 0.3)
        async with running_server(edge_profile=profile) as server:
            ctx = zmq.asyncio.Context.instance()
            drone = RawDrone(ctx, server.endpoint)
            try:
                first = await drone.ask([request_header(seq=1), jpeg()])  # starts the worker
                assert first.error == E.ERROR_NONE, first.error_detail
                session = server.sessions["d1"]
                await drone.send([request_header(seq=2), jpeg()])
                await wait_for(lambda: session._running is not None, what="seq 2 running")
                await drone.send([request_header(seq=3), jpeg()])  # waits behind 2
                await drone.send([request_header(seq=4), jpeg()])  # replaces 3
                # 5 waits behind 4 with a deadline shorter than 4's inference.
                replies = [await drone.recv() for _ in range(3)]
                got = {r.sequence: r for r in replies}
                assert got[3].error == E.ERROR_SUPERSEDED
                assert got[2].error == E.ERROR_NONE
                assert got[4].error == E.ERROR_NONE
                assert got[2].inference_time_ns >= 0.29e9 and got[2].padding_time_ns > 0
                served = server.counters.drone("d1").served
                await drone.send([request_header(seq=6), jpeg()])
                await wait_for(lambda: session._running is not None, what="seq 6 running")
                await drone.send([request_header(seq=7, deadline_after_ns=50_000_000), jpeg()])
                replies = [await drone.recv() for _ in range(2)]
                got = {r.sequence: r for r in replies}
                assert got[6].error == E.ERROR_NONE
                assert got[7].error == E.ERROR_DEADLINE
                assert "deadline passed" in got[7].error_detail
                assert got[7].inference_time_ns == 0  # never computed
                assert server.counters.drone("d1").served == served + 1
                stats = server.stats()
                assert stats.counters["error_superseded"] == 1
                assert stats.counters["error_deadline"] == 1
            finally:
                drone.close()

    asyncio.run(run())


def test_client_deadline_falls_back_in_time(tmp_path: Path) -> None:
    async def run() -> None:
        async with (
            running_server(edge_profile=slow_profile(tmp_path, 0.5)) as server,
            client(server) as c,
        ):
            assert (await offload(c, jpeg(), deadline_s=30)).ok  # worker up
            t0 = time.monotonic()
            res = await offload(c, jpeg(), deadline_s=0.1)
            waited = time.monotonic() - t0
            assert res.status is OffloadStatus.TIMEOUT
            assert waited < 0.3  # by its deadline, not the edge's 0.5 s
            await wait_for(lambda: c.counters.late_replies == 1, what="the late reply")

    asyncio.run(run())


def test_every_bad_input_gets_its_error_while_a_good_drone_is_served() -> None:
    async def run() -> None:
        async with running_server(
            allowed_drones=frozenset({"good", "bad"}), max_rate_hz=50.0, burst=10
        ) as server:
            ctx = zmq.asyncio.Context.instance()
            good_results: list[OffloadStatus] = []
            stop = asyncio.Event()

            async def good_drone() -> None:
                async with client(server, "good") as c:
                    while not stop.is_set():
                        res = await offload(c, jpeg(seed=1), deadline_s=10.0)
                        good_results.append(res.status)
                        await asyncio.sleep(0.02)  # a 50 Hz camera, inside its rate

            task = asyncio.create_task(good_drone())
            await wait_for(lambda: OffloadStatus.OK in good_results, 30, "the good drone")
            bad = RawDrone(ctx, server.endpoint)
            big = np.random.default_rng(0).integers(0, 255, (600, 600), np.uint8)
            import cv2

            ok, big_jpeg = cv2.imencode(".jpg", big)
            assert ok
            bomb = bytearray(jpeg())
            i = bomb.index(b"\xff\xc0")
            bomb[i + 5 : i + 9] = (60000).to_bytes(2, "big") * 2
            cases = [
                ([request_header("bad")], E.ERROR_BAD_REQUEST),
                ([request_header("bad"), jpeg(), b"x"], E.ERROR_BAD_REQUEST),
                ([b"\x0a\xff\xff", jpeg()], E.ERROR_BAD_REQUEST),
                ([request_header("bad", protocol_version=2), jpeg()], E.ERROR_VERSION),
                ([request_header("bad"), b"not a jpeg at all"], E.ERROR_BAD_IMAGE),
                ([request_header("bad"), jpeg()[:500]], E.ERROR_BAD_IMAGE),
                ([request_header("bad", resolution_px=448), bytes(big_jpeg)], E.ERROR_TOO_LARGE),
                ([request_header("bad"), b"\xff\xd8" + b"\x00" * 300_000], E.ERROR_TOO_LARGE),
                ([request_header("bad"), bytes(bomb)], E.ERROR_TOO_LARGE),
                ([request_header("intruder"), jpeg()], E.ERROR_UNKNOWN_DRONE),
            ]
            try:
                for frames, error in cases:
                    reply = await bad.ask(frames)
                    assert reply.error == error, (error, reply.error_detail)
                    assert reply.error_detail
                # A flood: 2000 requests as fast as another process can send them.
                replies = await asyncio.to_thread(flood, server.endpoint, "bad", 2000)
                errors = {r.error for r in replies}
                assert E.ERROR_OVERLOADED in errors
                n_good_before = len(good_results)
                await wait_for(
                    lambda: len(good_results) >= n_good_before + 10, 20, "service after it"
                )
            finally:
                stop.set()
                await task
                bad.close()
            assert set(good_results) == {OffloadStatus.OK}, good_results
            stats = server.stats()
            c = stats.counters
            assert c["malformed"] >= 4 and c["error_bad_image"] >= 2
            assert c["error_too_large"] >= 3 and c["error_unknown_drone"] == 1
            assert c["flood_dropped"] > 0
            assert len(replies) < 2000  # dropped, not all answered
            good = next(d for d in stats.drones if d.drone_id == "good")
            assert good.served == len(good_results) and not good.errors

    asyncio.run(run())


def flood(endpoint: str, drone_id: str, n: int) -> list[OffloadReply]:
    """Send ``n`` requests back to back from a thread of its own, then collect replies
    until none comes for 2 s."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(endpoint)
    data = jpeg()
    try:
        for k in range(n):
            sock.send_multipart([request_header(drone_id, seq=100 + k), data])
        replies = []
        while sock.poll(2000):
            reply = OffloadReply()
            reply.ParseFromString(sock.recv_multipart()[0])
            replies.append(reply)
        return replies
    finally:
        sock.close(0)
        ctx.term()


def test_a_worker_killed_with_sigkill_is_replaced(tmp_path: Path) -> None:
    async def run() -> None:
        async with (
            running_server(edge_profile=slow_profile(tmp_path, 0.4)) as server,
            client(server) as c,
        ):
            assert (await offload(c, jpeg(), deadline_s=30)).ok
            container = server.sessions["d1"].container
            pid = container.pid
            assert pid is not None
            pending = asyncio.create_task(offload(c, jpeg(), deadline_s=30))
            await wait_for(lambda: server.sessions["d1"]._running is not None, what="running")
            await asyncio.sleep(0.05)  # inside the 0.4 s inference
            os.kill(pid, signal.SIGKILL)
            res = await pending
            assert res.status is OffloadStatus.EDGE_ERROR
            assert res.reply is not None and res.reply.error == E.ERROR_WORKER_RESTARTED
            again = await offload(c, jpeg(), deadline_s=30)
            assert again.ok, again.detail
            assert again.reply is not None and again.reply.worker_restarts == 1
            assert container.pid not in (None, pid)
            assert server.stats().drones[0].worker_restarts == 1

    asyncio.run(run())


def test_idle_drone_is_released_and_comes_back() -> None:
    async def run() -> None:
        async with running_server(idle_timeout_s=0.3, tau_s=0.2) as server, client(server) as c:
            assert (await offload(c, jpeg(), deadline_s=30)).ok
            pid = server.sessions["d1"].container.pid
            await wait_for(lambda: "d1" not in server.sessions, 10, "release")
            assert pid is not None
            await wait_for(lambda: not _alive(pid), 10, "worker exit")
            assert (await offload(c, jpeg(), deadline_s=30)).ok
            assert server.stats().counters["drones_left"] == 1

    asyncio.run(run())


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purpose.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_unreachable_edge_fails_fast() -> None:
    async def run() -> None:
        async with running_server() as server:
            endpoint = server.endpoint
        from onboard.io.offload_client import OffloadClient, OffloadClientConfig

        c = OffloadClient(OffloadClientConfig(endpoint, "d1"))
        await c.start()
        try:
            t0 = time.monotonic()
            res = await offload(c, jpeg(), deadline_s=5.0)
            assert res.status is OffloadStatus.UNREACHABLE
            # far below the 5 s deadline it would wait out if it did not fail fast; a loose
            # bound, since a shared machine can stall a process for tens of ms
            assert time.monotonic() - t0 < 1.0
        finally:
            await c.close()

    asyncio.run(run())


def test_a_hung_worker_is_killed_and_replaced() -> None:
    async def run() -> None:
        async with running_server(job_timeout_s=0.3) as server:
            drone = RawDrone(zmq.asyncio.Context.instance(), server.endpoint)
            try:
                assert (await drone.ask([request_header(seq=1), jpeg()])).error == E.ERROR_NONE
                pid = server.sessions["d1"].container.pid
                assert pid is not None
                os.kill(pid, signal.SIGSTOP)  # alive but silent: a hang
                reply = await drone.ask(
                    [request_header(seq=2, deadline_after_ns=500_000_000), jpeg()]
                )
                assert reply.error == E.ERROR_WORKER_RESTARTED
                assert "no answer within 0.5 s" in reply.error_detail
                reply = await drone.ask([request_header(seq=3), jpeg()])
                assert reply.error == E.ERROR_NONE and reply.worker_restarts == 1
            finally:
                drone.close()

    asyncio.run(run())


def test_a_worker_that_cannot_start_is_reported() -> None:
    async def run() -> None:
        async with running_server(start_timeout_s=0.001) as server:
            drone = RawDrone(zmq.asyncio.Context.instance(), server.endpoint)
            try:
                await drone.send([request_header(seq=1, deadline_after_ns=10**9), jpeg()])
                reply = await drone.recv()
                assert reply.error in (E.ERROR_INTERNAL, E.ERROR_DEADLINE)
                await wait_for(lambda: server.sessions["d1"].container.failure is not None)
                reply = await drone.ask([request_header(seq=2, deadline_after_ns=10**8), jpeg()])
                assert reply.error == E.ERROR_INTERNAL
                assert "failed to start" in reply.error_detail
            finally:
                drone.close()

    asyncio.run(run())


def test_stats_and_allocations_are_published() -> None:
    from a3d.msgs.edge_pb2 import EdgeStats
    from a3d.wire import STATS_TOPIC

    async def run() -> None:
        async with running_server(stats_interval_s=0.1, tau_s=0.1) as server, client(server) as c:
            sub = zmq.asyncio.Context.instance().socket(zmq.SUB)
            sub.setsockopt(zmq.LINGER, 0)
            sub.setsockopt(zmq.SUBSCRIBE, STATS_TOPIC + b"\x00")
            sub.connect(server.pub_endpoint)
            try:
                assert (await offload(c, jpeg(), deadline_s=30)).ok
                stats = EdgeStats()
                # The first frames may predate the request: read until one counts it.
                while stats.counters["received"] < 1:
                    frame = await asyncio.wait_for(sub.recv(), 10)
                    stats.ParseFromString(frame[len(STATS_TOPIC) + 1 :])
                assert stats.controller in ("cgroup-v1", "cgroup-v2", "threads")
                # Rounds every tau: the epoch keeps growing and reaches the drone.
                first = c.allocation.epoch if c.allocation else 0
                await wait_for(lambda: c.allocation is not None and c.allocation.epoch > first + 2)
            finally:
                sub.close(0)

    asyncio.run(run())
