"""Local inference: off the event loop, padded to the onboard device profile."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator

import numpy as np
import pytest

from a3d.device_profile import OnboardProfile
from a3d.nav.engines import NavEngine, load_engine
from onboard.io.local_inference import LocalInference


@pytest.fixture(scope="module")
def engine() -> Iterator[NavEngine]:
    e = load_engine("onnx", threads=1)
    yield e


def test_padded_to_the_profile_while_the_loop_stays_responsive(engine: NavEngine) -> None:
    profile = OnboardProfile("slow", {448: 0.3, 224: 0.1, 112: 0.05})
    local = LocalInference(engine, profile)
    img = np.random.default_rng(0).integers(0, 255, (448, 448), dtype=np.uint8)

    async def run() -> tuple[float, list[float]]:
        ticks: list[float] = []

        async def ticker() -> None:
            while True:
                ticks.append(time.monotonic())
                await asyncio.sleep(0.01)

        t = asyncio.create_task(ticker())
        res = await local.infer(img, 448)
        t.cancel()
        return res.latency_s, ticks

    latency, ticks = asyncio.run(run())
    assert latency >= 0.3  # padded up to the device's latency
    gaps = np.diff(ticks)
    assert len(ticks) > 10 and gaps.max() < 0.25  # the loop kept running meanwhile
    ref = engine.infer(img, 448)
    out = asyncio.run(local.infer(img, 448)).output
    assert out == ref


def test_probe_runs_both_resolutions(engine: NavEngine) -> None:
    local = LocalInference(engine)
    img = np.full((448, 448), 128, np.uint8)
    high, low = asyncio.run(local.probe(img))
    assert high == engine.infer(img, 448) and low == engine.infer(img, 112)
