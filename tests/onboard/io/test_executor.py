"""The executor against a real edge server on loopback: offload, and every fallback."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest

from a3d import msgs
from a3d.clock import MonotonicClock
from a3d.nav.edge_view import decode_gray_jpeg, encode_for_edge
from a3d.nav.engines import load_engine
from a3d.scheduler.actions import Action
from onboard.core.edge_fallback import FallbackConfig
from onboard.io.camera.base import CameraFrame
from onboard.io.executor import Executor
from onboard.io.local_inference import LocalInference
from onboard.io.offload_client import OffloadClient, OffloadClientConfig
from tests.groundstation.edge_harness import (
    client,
    frame,
    jpeg,
    offload,
    running_server,
    slow_profile,
)
from tests.mocks.single_resolution_weights import write_straight_dronet

FB = msgs.NavDecision.Fallback
EDGE = Action(224, True, 95)


def _frame(seq: int = 1) -> CameraFrame:
    return CameraFrame(frame(seq), 1_000 + seq, seq, "test")


@pytest.fixture(scope="module")
def local() -> LocalInference:
    return LocalInference(load_engine("onnx", threads=1))


def test_offload_then_local_when_asked(local: LocalInference) -> None:
    samples: list[msgs.LinkSample] = []

    async def run() -> None:
        async with running_server() as server, client(server) as c:
            # A deadline no loaded CI machine misses: this test is about the happy path.
            cfg = FallbackConfig(offload_deadline_s=10.0)
            ex = Executor(local, c, MonotonicClock(), cfg, on_link_sample=samples.append)
            f = _frame()
            d = await ex.decide(f, EDGE, "fixed")
            assert d.location == msgs.Location.LOCATION_EDGE and d.fallback == FB.FALLBACK_NONE
            assert d.capture_time_ns == f.capture_time_ns and d.frame_sequence == 1
            assert 0 < d.sent_time_ns < d.received_time_ns <= d.ready_time_ns
            assert d.request_bytes > 0 and d.action.policy == "fixed"
            # the edge ran the model on exactly what the drone sent
            sent = decode_gray_jpeg(encode_for_edge(f.image, 224, 95))
            assert sent is not None
            ref = local.engine.infer(sent, 224)
            assert d.steering_rad == pytest.approx(ref.steering_rad, abs=1e-4)
            assert d.collision_prob == pytest.approx(ref.collision_prob, abs=1e-4)
            onboard = await ex.decide(f, Action(448, False, 0))
            assert onboard.location == msgs.Location.LOCATION_ONBOARD
            assert onboard.sent_time_ns == 0 and onboard.request_bytes == 0
        assert samples and samples[0].bandwidth_mbit_s > 0 and samples[0].rtt_s > 0
        assert ex.bandwidth.samples == 1  # the same transfer refreshed the estimate

    asyncio.run(run())


def test_absent_edge_falls_back_at_once(local: LocalInference) -> None:
    async def run() -> None:
        c = OffloadClient(OffloadClientConfig("tcp://127.0.0.1:1", "d1"))  # nobody there
        await c.start()
        try:
            ex = Executor(local, c, MonotonicClock())
            d = await ex.decide(_frame(), EDGE)
            assert d.location == msgs.Location.LOCATION_ONBOARD
            assert d.fallback == FB.FALLBACK_EDGE_ABSENT
            assert math.isfinite(d.steering_rad)
            no_client = Executor(local, None, MonotonicClock())
            assert (await no_client.decide(_frame(), EDGE)).fallback == FB.FALLBACK_EDGE_ABSENT
        finally:
            await c.close()

    asyncio.run(run())


def test_late_edge_falls_back_by_the_deadline_then_backs_off(
    local: LocalInference, tmp_path: Path
) -> None:
    async def run() -> None:
        async with (
            running_server(edge_profile=slow_profile(tmp_path, 2.0)) as server,
            client(server) as c,
        ):
            cfg = FallbackConfig(offload_deadline_s=0.2, edge_backoff_s=30.0)
            ex = Executor(local, c, MonotonicClock(), cfg)
            loop = asyncio.get_running_loop()
            for i in range(2):
                t = loop.time()
                d = await ex.decide(_frame(i + 1), EDGE)
                assert d.fallback == FB.FALLBACK_EDGE_LATE
                assert d.location == msgs.Location.LOCATION_ONBOARD
                assert loop.time() - t < 1.5  # by the deadline, not the edge's 2 s
            # two failures in a row: the edge is skipped for a while, no deadline paid
            t = loop.time()
            d = await ex.decide(_frame(3), EDGE)
            assert d.fallback == FB.FALLBACK_EDGE_ABSENT and d.sent_time_ns == 0
            assert loop.time() - t < 0.15

    asyncio.run(run())


def test_probe_measures_the_link(local: LocalInference) -> None:
    samples: list[msgs.LinkSample] = []

    async def run() -> None:
        async with running_server() as server, client(server) as c:
            ex = Executor(local, c, MonotonicClock(), on_link_sample=samples.append)
            res = await ex.probe(np.asarray(frame(2)), 5)
            assert res is not None and res.ok

    asyncio.run(run())
    assert len(samples) == 1 and samples[0].bytes > 1000


@pytest.fixture(scope="module")
def straight_dronet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_straight_dronet(tmp_path_factory.mktemp("dronet"))


def test_a_single_resolution_set_runs_every_action_at_its_own(straight_dronet: Path) -> None:
    """The original DroNet takes 200 px only: an action at 448 or 112 px runs at 200 px
    with DroNet's crop on board and on the edge (which refuses another resolution), so
    nothing is resized to a resolution the network never saw."""
    weights = str(straight_dronet)
    local = LocalInference(load_engine("onnx", threads=1, weights_dir=weights))
    assert local.served_px(448) == local.served_px(112) == 200

    async def run() -> None:
        async with running_server(weights=weights) as server, client(server) as c:
            assert server.limits.resolutions_px == (200,)
            ex = Executor(local, c, MonotonicClock(), FallbackConfig(offload_deadline_s=10.0))
            f = _frame()
            d = await ex.decide(f, Action(448, True, 95), "fixed")
            assert d.location == msgs.Location.LOCATION_EDGE and d.fallback == FB.FALLBACK_NONE
            assert d.action.resolution_px == 448  # the scheduler's choice stays on record
            sent = encode_for_edge(f.image, 200, 95, "dronet")
            seen = decode_gray_jpeg(sent)
            assert seen is not None and seen.shape == (200, 200)
            ref = local.engine.infer(seen, 200)
            assert d.steering_rad == pytest.approx(ref.steering_rad, abs=1e-6)
            # the project's centre crop would have given another answer
            centre = decode_gray_jpeg(encode_for_edge(f.image, 200, 95))
            assert centre is not None
            other = local.engine.infer(centre, 200)
            assert abs(other.steering_rad - ref.steering_rad) > 1e-5
            onboard = await ex.decide(f, Action(112, False, 0))
            assert onboard.location == msgs.Location.LOCATION_ONBOARD
            assert onboard.steering_rad == pytest.approx(
                local.engine.infer(f.image, 200).steering_rad, abs=1e-7
            )
            # a drone asking for a resolution the set has not got is told so
            refused = await offload(c, jpeg(448, seed=3), resolution_px=448)
            assert refused.reply is not None
            assert "not served" in refused.reply.error_detail
            assert "[200]" in refused.reply.error_detail

    asyncio.run(run())
