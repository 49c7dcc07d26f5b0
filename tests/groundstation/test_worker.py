"""The serving container's core: decode + infer as local inference does, pad to a profile."""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import os
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from a3d.device_profile import EdgeProfile
from a3d.msgs import OffloadReply, OffloadRequest
from a3d.msgs.edge_pb2 import EdgeWorkerConfig
from a3d.nav.edge_view import decode_gray_jpeg
from a3d.nav.engines import load_engine
from groundstation.config import EdgeServerConfig
from groundstation.container import ServingContainer, Share, WorkerOptions
from groundstation.worker import (
    LogThrottle,
    WorkerArgs,
    WorkerCore,
    parse_worker_args,
    resolved_kind,
)
from tests.groundstation.edge_harness import jpeg


@pytest.fixture(scope="module")
def core() -> WorkerCore:
    c = WorkerCore("onnx", None)
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=math.nan))
    return c


def req(r: int) -> OffloadRequest:
    return OffloadRequest(drone_id="d1", sequence=3, capture_time_ns=9, resolution_px=r)


@pytest.mark.parametrize("r", [448, 224, 112])
def test_result_is_local_inference_on_the_same_jpeg(core: WorkerCore, r: int) -> None:
    data = jpeg(r, 60, seed=r)
    reply = core.serve(req(r), data)
    assert reply.error == OffloadReply.ERROR_NONE, reply.error_detail
    img = decode_gray_jpeg(data)
    assert img is not None
    local = load_engine("onnx", 1).infer(img, r)
    assert reply.steering_rad == pytest.approx(local.steering_rad, abs=1e-4)
    assert reply.collision_prob == pytest.approx(local.collision_prob, abs=1e-4)
    assert reply.inference_time_ns > 0 and reply.decode_time_ns > 0
    assert reply.inference_cpu_time_ns > 0 and reply.padding_time_ns == 0
    assert (reply.sequence, reply.capture_time_ns, reply.worker_threads) == (3, 9, 1)


def test_padding_follows_the_profile_at_the_share() -> None:
    prof = EdgeProfile("p", (1.0, 2.0), {r: (0.08, 0.04) for r in (448, 224, 112)})
    c = WorkerCore("onnx", prof)
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=2.0))
    reply = c.serve(req(224), jpeg(224))
    assert reply.inference_time_ns == pytest.approx(40e6, abs=15e6)
    assert reply.padding_time_ns > 20e6
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=1.0))
    assert c.serve(req(224), jpeg(224)).inference_time_ns == pytest.approx(80e6, abs=15e6)


def test_undecodable_and_wrong_size_images(core: WorkerCore) -> None:
    data = bytearray(jpeg(224))
    # Keep the markers, wreck the entropy-coded data: decodes to something or nothing,
    # never a crash; the size check catches a wrong-sized picture.
    reply = core.serve(req(112), bytes(data))
    assert reply.error == OffloadReply.ERROR_BAD_IMAGE
    assert "expected 112x112" in reply.error_detail
    reply = core.serve(req(224), b"\xff\xd8\xff\xd9")
    assert reply.error == OffloadReply.ERROR_BAD_IMAGE
    assert "decoded to nothing" in reply.error_detail


def test_thread_change_reloads_and_fastest_resolves_once() -> None:
    loads: list[tuple[str, int]] = []

    def loader(kind: str, threads: int):  # type: ignore[no-untyped-def]
        loads.append((kind, threads))
        return load_engine("onnx", threads)

    c = WorkerCore("fastest", None, loader)
    c.configure(EdgeWorkerConfig(threads=1))
    c.configure(EdgeWorkerConfig(threads=1))
    c.configure(EdgeWorkerConfig(threads=2))
    assert loads == [("fastest", 1), ("onnx", 2)]
    assert resolved_kind(load_engine("onnx", 1)) == "onnx"
    assert np.isfinite(c.serve(req(112), jpeg(112)).steering_rad)


def _corrupt(data: bytes) -> bytes:
    """Keep the headers, wreck a stretch of entropy-coded data: libjpeg still decodes it
    (grey where data is missing) and complains on stderr."""
    bad = bytearray(data)
    mid = len(bad) // 2
    bad[mid : mid + 50] = b"\xff" * 50
    return bytes(bad)


def test_a_corrupt_jpeg_is_refused_and_logged_once_per_interval(
    caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture[str]
) -> None:
    c = WorkerCore("onnx", None)
    c.configure(EdgeWorkerConfig(threads=1, enforced_cores=1.0, profile_cores=math.nan))
    bad = _corrupt(jpeg(224))
    with caplog.at_level(logging.WARNING, logger="groundstation.worker"):
        replies = [c.serve(req(224), bad) for _ in range(6)]
    for r in replies:  # every one refused (and so counted by the front end)
        assert r.error == OffloadReply.ERROR_BAD_IMAGE
        assert r.error_detail.startswith("corrupt JPEG: ")
    lines = [r.getMessage() for r in caplog.records if "corrupt JPEG" in r.getMessage()]
    assert len(lines) == 1 and lines[0].startswith("1 corrupt JPEG(s) from d1")
    assert "Corrupt JPEG" not in capfd.readouterr().err  # libjpeg's own lines caught
    good = c.serve(req(224), jpeg(224))
    assert good.error == OffloadReply.ERROR_NONE, good.error_detail
    os.write(2, b"after\n")  # fd 2 is the real stderr again
    assert "after" in capfd.readouterr().err


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])  # a loaded CI machine
@given(st.lists(st.floats(0.0, 100.0, allow_nan=False), max_size=60))
def test_log_throttle_admits_a_line_per_interval_and_counts_every_event(
    times: list[float],
) -> None:
    throttle = LogThrottle(10.0)
    admitted: list[tuple[int, float, int]] = []  # (event index, time, events it reports)
    for i, t in enumerate(sorted(times)):
        n = throttle.admit(t)
        if n is not None:
            admitted.append((i, t, n))
    assert all(b[1] - a[1] >= 10.0 for a, b in itertools.pairwise(admitted))
    if times:  # the first event is reported at once; each line counts what it stands for
        assert admitted[0][:3:2] == (0, 1)
        for a, b in itertools.pairwise(admitted):
            assert b[2] == b[0] - a[0]
        held_after_last_line = len(times) - 1 - admitted[-1][0]
        assert sum(n for *_, n in admitted) + held_after_last_line == len(times)


class _CpuRecorder:
    """A container controller that records the quotas it is told to apply."""

    def __init__(self) -> None:
        self.cores: list[float] = []

    def set_cpu(self, container: object, cores: float) -> None:
        self.cores.append(cores)


def test_a_share_of_zero_keeps_the_threads_and_waits_for_the_running_request() -> None:
    async def scenario() -> None:
        rec = _CpuRecorder()
        c = ServingContainer(
            "d1",
            rec,  # type: ignore[arg-type]
            None,  # type: ignore[arg-type]
            Path("/nonexistent"),
            WorkerOptions(),
            Share(2.0, 2.0, 2, math.nan),
            os.getpid(),
            time.monotonic_ns,
        )
        c._container = SimpleNamespace(process=SimpleNamespace(returncode=None))  # type: ignore[assignment]
        async with c._lock:  # a request is running
            drop = asyncio.create_task(c.set_share(Share(0.0, 0.01, 1, math.nan)))
            await asyncio.sleep(0.05)
            assert rec.cores == []  # it finishes under the share it started with
            assert (c.share.enforced_cores, c.share.threads) == (0.0, 2)  # threads kept
        await drop
        assert rec.cores == [0.01]  # then the idle quota
        async with c._lock:
            drop = asyncio.create_task(c.set_share(Share(0.0, 0.01, 1, math.nan)))
            await asyncio.sleep(0)
            await c.set_share(Share(1.0, 1.0, 1, math.nan))  # the share came back
        await drop
        assert rec.cores == [0.01, 1.0] and c.share.threads == 1  # the newer share stands

    asyncio.run(scenario())


@pytest.mark.parametrize("profile", [None, "paper_workstation"])
def test_the_worker_reads_back_the_command_line_its_container_writes(profile: str | None) -> None:
    args = WorkerArgs(
        endpoint="ipc:///tmp/x.ipc",
        drone_id="d1",
        engine="onnx",
        edge_profile=profile,
        parent_pid=7,
    )
    assert parse_worker_args(args.argv()) == args


def test_a_worker_is_started_with_the_edge_servers_defaults() -> None:
    cfg, opts = EdgeServerConfig(), WorkerOptions()
    assert (opts.engine, opts.edge_profile, opts.start_timeout_s) == (
        cfg.engine,
        cfg.edge_profile,
        cfg.start_timeout_s,
    )
